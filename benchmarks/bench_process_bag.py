"""Offline processing speed: process_bag end to end as a multiple of real time, and its memory.

For every reference bag (bags/*) and each of three modes -- the default (zero-lag velocity),
``detected`` (the default with the friction's 'detected' contact mode) and ``--causal`` -- a
freshly started process runs process_bag twice on it: the first run is the figure of a fresh
process (its first reads, parses and allocations; on numba's JIT, with no AOT kernels built, also
numba's start-up at the first kernel call), the second that of a warm one. Each line names the
kernels the process ran (aot, jit or python: needle_force_estimator.jit.BACKEND).
The default mode's process then reads the same bag by the same reader, bare (every chunk read,
the joint and wrench chunks decompressed and their columns decoded, nothing estimated or
written). Then a one-hour 1 kHz bag is simulated (identification profile, 180 cycles at
0.05 Hz) and process_bag is run on it in each mode as a whole process, interpreter start
included. Figures: x real time (bag duration / wall time; the tool's own summary line for
in-process runs), bare read x real time, peak RSS. On a shared machine wall time also counts
the other processes' share of the cores: the load average is printed.

    python benchmarks/bench_process_bag.py [--params-file YAML] [--no-hour] [--hour-seconds S]
        [--keep-hour DIR] [--modes default,detected,causal] [BAG ...]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r'''
import contextlib, io, json, re, resource, sys, time
from pathlib import Path
from needle_force_estimator.cli import process_bag
from needle_force_estimator.offline import process as process_stream
bag, out, read_too, params = sys.argv[1], sys.argv[2], sys.argv[3] == '1', sys.argv[4:]
runs = []
for k in range(2):
    buf = io.StringIO()
    cpu = time.process_time()
    with contextlib.redirect_stdout(buf):
        code = process_bag.main([bag, f'{out}/run{k}', '--quiet', '--overwrite', *params])
    cpu = time.process_time() - cpu
    # (the summary line: a tissue choice's line may follow it)
    line = next(text for text in buf.getvalue().splitlines() if 'x real time' in text)
    m = re.search(r' in ([0-9.]+) s \(([0-9]+)x real time; start-up ([0-9.]+) s \((\w+) '
                  r'kernels\), then ([0-9]+)x', line)
    runs.append({'code': code, 'seconds': float(m.group(1)), 'x': int(m.group(2)),
                 'startup': float(m.group(3)), 'kernels': m.group(4),
                 'after_startup': int(m.group(5)),
                 'cpu': cpu, 'line': line})
read = span = None
if read_too:
    t0 = time.perf_counter()
    joints, wrenches, span = process_stream.read_only(
        Path(bag), joint_topic='/needle/joint_states', wrench_topic='/needle/wrench',
        joint='needle_insertion')
    read = time.perf_counter() - t0
print(json.dumps({'runs': runs, 'read_seconds': read, 'span': span,
                  'rss_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
'''

DETECTED = '/**/friction_estimator:\n  ros__parameters:\n    contact_mode: detected\n'
MODES = ('default', 'detected', 'causal')


def _mode_args(mode: str, params: list[str], detected: Path) -> list[str]:
    if mode == 'detected':
        return [*params, '--params-file', str(detected)]
    return [*params, '--causal'] if mode == 'causal' else params


def _child(bag: Path, out: Path, params: list[str], read: bool = False) -> dict:
    result = subprocess.run([sys.executable, '-c', CHILD, str(bag), str(out),
                             '1' if read else '0', *params],
                            capture_output=True, text=True, check=True)
    return json.loads(result.stdout.strip().splitlines()[-1])


def _report(name: str, by_mode: dict[str, dict]) -> None:
    """One line per bag: each mode's fresh (1st) and warm (2nd) run, the bare read."""
    default = by_mode.get('default') or next(iter(by_mode.values()))
    span = default['span']
    parts = [f'{name:<22} {span:7.1f} s  {default["runs"][0]["kernels"]}']
    for mode, figures in by_mode.items():
        first, second = figures['runs']
        parts.append(f'{mode} {first["x"]:4d}x ({first["after_startup"]:4d}x after '
                     f'{first["startup"]:.2f} s start-up)/{second["x"]:4d}x')
    parts.append(f'bare read {span / default["read_seconds"]:5.0f}x' if span else 'bare read -')
    parts.append(f'peak RSS {max(f["rss_mb"] for f in by_mode.values()):.0f} MB')
    print('  '.join(parts), flush=True)


def make_long_bag(path: Path, seconds: float) -> float:
    """Simulate an identification run of about ``seconds`` into a bag; returns its duration."""
    sys.path.insert(0, str(ROOT / 'tools'))
    import make_reference_bags as ref
    import numpy as np

    from needle_force_estimator.bag import BagWriter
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


def _whole_process(bag: Path, out: Path, params: list[str]
                   ) -> tuple[float, float, str, float]:
    """process_bag as its own process: wall seconds from spawn to exit, peak RSS [MB], line,
    CPU seconds (user + system)."""
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, '-m', 'needle_force_estimator.cli.process_bag',
                             str(bag), str(out), '--quiet', '--overwrite', *params],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.read().strip()
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if proc.returncode:
        raise SystemExit(f'process_bag exited {proc.returncode}')
    return wall, usage.ru_maxrss / 1024, line, usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='*', help='bags (default: every reference bag)')
    parser.add_argument('--params-file', help='process_bag --params-file')
    parser.add_argument('--no-hour', action='store_true', help='skip the one-hour bag')
    parser.add_argument('--hour-seconds', type=float, default=3600.0)
    parser.add_argument('--keep-hour', help='make (or reuse) the long bag in this directory')
    parser.add_argument('--modes', default=','.join(MODES),
                        help=f'comma-separated, of {", ".join(MODES)}')
    args = parser.parse_args()
    params = ['--params-file', args.params_file] if args.params_file else []
    modes = [m for m in args.modes.split(',') if m]
    if not modes or set(modes) - set(MODES):
        parser.error(f'--modes: of {", ".join(MODES)}')
    bags = [Path(b) for b in args.bags] or sorted(
        p for p in (ROOT / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
    print(f'(machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f})')
    print('per bag: duration, kernels; per mode: x real time of process_bag in a fresh process '
          '(1st run; in brackets without its start-up stage) / the same process\'s 2nd run, from '
          'its summary line', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        detected = Path(tmp) / 'detected.yaml'
        detected.write_text(DETECTED)
        for bag in bags:
            _report(bag.name, {mode: _child(bag, Path(tmp) / bag.name,
                                            _mode_args(mode, params, detected),
                                            read=mode == modes[0]) for mode in modes})
        print(f'(load average {os.getloadavg()[0]:.1f})')
        if args.no_hour:
            return
        where = Path(args.keep_hour) if args.keep_hour else Path(tmp)
        long_bag = where / f'identification_{int(args.hour_seconds)}s'
        if not (long_bag / 'metadata.yaml').is_file():
            t0 = time.perf_counter()
            # in a process of its own: simulating an hour takes ~0.8 GB, and a child spawned
            # from a process that size reports that size as its peak RSS (fork before exec)
            with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as pool:
                duration = pool.submit(make_long_bag, long_bag, args.hour_seconds).result()
            print(f'made {long_bag.name}: {duration:.0f} s simulated in '
                  f'{time.perf_counter() - t0:.0f} s', flush=True)
        t0 = time.perf_counter()
        _, _, span = _read_only(long_bag)
        read = time.perf_counter() - t0
        print(f'{long_bag.name}: {span:.0f} s, bare read {span / read:.0f}x real time (in this '
              'process)', flush=True)
        for mode in modes:
            wall, rss, line, cpu = _whole_process(long_bag, Path(tmp) / 'long_whole',
                                                  _mode_args(mode, params, detected))
            print(f'{long_bag.name} {mode} as a whole process (interpreter start included): '
                  f'{wall:.2f} s = {span / wall:.0f}x real time, peak RSS {rss:.0f} MB; CPU '
                  f'time {cpu:.2f} s = {span / cpu:.0f}x\n  {line}', flush=True)
        print(f'(load average {os.getloadavg()[0]:.1f})')


def _read_only(bag: Path) -> tuple[int, int, float]:
    from needle_force_estimator.offline import process as process_stream

    return process_stream.read_only(bag, joint_topic='/needle/joint_states',
                                    wrench_topic='/needle/wrench', joint='needle_insertion')


if __name__ == '__main__':
    main()
