"""Offline processing speed: process_bag end to end as a multiple of real time, and its memory.

For every reference bag (bags/*) a fresh process runs process_bag twice on it (the first run
pays whatever the JIT compiles; the second is compile-free) and then the bare read of the same
bag by the same reader (every chunk read, the joint and wrench chunks decompressed and their
columns decoded, nothing estimated or written). Then a one-hour 1 kHz bag is simulated
(identification profile, 180 cycles at 0.05 Hz) and process_bag is run on it as a whole
process, interpreter start included, and twice in one process. Figures: x real time (bag
duration / wall time; the tool's own summary line for in-process runs), read-only x real time,
process / read ratio, peak RSS, and the second run's CPU time (on a shared machine wall time
also counts the other processes' share of the cores).

    python benchmarks/bench_process_bag.py [--params-file YAML] [--no-hour] [--hour-seconds S]
        [--keep-hour DIR] [BAG ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import contextlib, io, json, re, resource, sys, time
from pathlib import Path
from needle_force_estimator.tools import process_bag, process_stream
bag, out, params = sys.argv[1], sys.argv[2], sys.argv[3:]
runs = []
for k in range(2):
    buf = io.StringIO()
    cpu = time.process_time()
    with contextlib.redirect_stdout(buf):
        code = process_bag.main([bag, f'{out}/run{k}', '--quiet', '--overwrite', *params])
    cpu = time.process_time() - cpu
    line = buf.getvalue().strip().splitlines()[-1]
    m = re.search(r' in ([0-9.]+) s \(([0-9]+)x real time', line)
    runs.append({'code': code, 'seconds': float(m.group(1)), 'x': int(m.group(2)),
                 'cpu': cpu, 'line': line})
t0 = time.perf_counter()
joints, wrenches, span = process_stream.read_only(
    Path(bag), joint_topic='/needle/joint_states', wrench_topic='/needle/wrench',
    joint='needle_insertion')
read = time.perf_counter() - t0
print(json.dumps({'runs': runs, 'read_seconds': read, 'span': span,
                  'rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''


def _child(bag: Path, out: Path, params: list[str]) -> dict:
    result = subprocess.run([sys.executable, '-c', CHILD, str(bag), str(out), *params],
                            capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def _report(name: str, figures: dict) -> None:
    first, second = figures['runs']
    span = figures['span']
    read_x = span / figures['read_seconds']
    print(f'{name:<22} {span:8.1f} s  1st run {first["x"]:5d}x ({first["seconds"]:.2f} s)  '
          f'2nd run {second["x"]:5d}x ({second["seconds"]:.2f} s)  bare read {read_x:6.0f}x  '
          f'process/read {second["seconds"] / figures["read_seconds"]:4.1f}  '
          f'peak RSS {figures["rss_mb"]:.0f} MB  (2nd run CPU time {second["cpu"]:.2f} s = '
          f'{span / second["cpu"]:.0f}x)', flush=True)


def make_long_bag(path: Path, seconds: float) -> float:
    """Simulate an identification run of about ``seconds`` into a bag; returns its duration."""
    sys.path.insert(0, str(ROOT / 'tools'))
    import make_reference_bags as ref
    import numpy as np

    from needle_force_estimator.bagio import BagWriter
    from needle_robot_sim.simulator import Simulator, load_preset

    cycles = round(seconds * 0.05)
    params = {**load_preset('gellan_a_needle_a'), 'profile': 'identification',
              'profile.frequency': 0.05, 'profile.amplitude': 0.025,
              'profile.cycles': float(cycles), 'seed': 11}
    sim = Simulator(params)
    decimation = sim.config.wrench_decimation
    piece = 10_000 - 10_000 % decimation
    order = [ref.JOINT_TOPIC, ref.CLOCK_TOPIC, ref.WRENCH_TOPIC, ref.TRUTH_TOPIC, ref.POSE_TOPIC]
    with BagWriter(path, compression='zstd') as bag:
        handles = [bag.add_topic(n, t, qos=q) for n, t, q in ref.TOPICS]
        by_name = {h.name: h for h in handles}
        distinct = [by_name[n] for n in order]
        while not sim.done:
            rec = sim.run(min(piece, sim.n_steps - sim.step_count), record=True)
            topics = ref.encode_recording(rec, decimation)
            stamps, rows, rank = [], [], []
            for k, name in enumerate(order):
                s, r = topics[name]
                stamps.append(s)
                flat, size = r.tobytes(), r.shape[1]
                rows.extend(flat[i * size:(i + 1) * size] for i in range(r.shape[0]))
                rank.append(np.full(s.shape[0], k))
            times = np.concatenate(stamps)
            ranks = np.concatenate(rank)
            perm = np.lexsort((ranks, times))
            bag.write_many(distinct, times[perm], [rows[i] for i in perm.tolist()],
                           topic_index=ranks[perm])
    return sim.duration


def _whole_process(bag: Path, out: Path, params: list[str]) -> tuple[float, float, str]:
    """process_bag as its own process: wall seconds from spawn to exit, peak RSS [MB], line."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, '-m', 'needle_force_estimator.tools.process_bag',
                             str(bag), str(out), '--quiet', '--overwrite', *params],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.read().strip()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if proc.returncode:
        raise SystemExit(f'process_bag exited {proc.returncode}')
    return wall, usage.ru_maxrss / 1024, line


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='*', help='bags (default: every reference bag)')
    parser.add_argument('--params-file', help='process_bag --params-file')
    parser.add_argument('--no-hour', action='store_true', help='skip the one-hour bag')
    parser.add_argument('--hour-seconds', type=float, default=3600.0)
    parser.add_argument('--keep-hour', help='make (or reuse) the long bag in this directory')
    args = parser.parse_args()
    params = ['--params-file', args.params_file] if args.params_file else []
    bags = [Path(b) for b in args.bags] or sorted(
        p for p in (ROOT / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
    print(f'(machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f})')
    with tempfile.TemporaryDirectory() as tmp:
        for bag in bags:
            _report(bag.name, _child(bag, Path(tmp) / bag.name, params))
        if args.no_hour:
            return
        where = Path(args.keep_hour) if args.keep_hour else Path(tmp)
        long_bag = where / f'identification_{int(args.hour_seconds)}s'
        if not (long_bag / 'metadata.yaml').is_file():
            t0 = time.perf_counter()
            duration = make_long_bag(long_bag, args.hour_seconds)
            print(f'made {long_bag.name}: {duration:.0f} s simulated in '
                  f'{time.perf_counter() - t0:.0f} s', flush=True)
        figures = _child(long_bag, Path(tmp) / 'long', params)
        _report(long_bag.name, figures)
        wall, rss, line = _whole_process(long_bag, Path(tmp) / 'long_whole', params)
        span = figures['span']
        print(f'{long_bag.name} as a whole process (interpreter start included): '
              f'{wall:.2f} s = {span / wall:.0f}x real time, peak RSS {rss:.0f} MB\n  {line}')


if __name__ == '__main__':
    main()
