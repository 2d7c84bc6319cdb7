"""Soak: the live pipeline plus the recorder at 1 kHz in real time for ten minutes.

robot_sim runs 002's identification profile (needle through a Gellan slab, a sinusoid) for
``--seconds`` of sim time at real time; velocity_observer, friction_estimator and
cutting_estimator (or ``--pipeline``: needle_pipeline) and bag_recorder run beside it. Printed:
each process's resident memory (RSS) after the warm-up and at the end and its growth, and what
each node accounts for on its inputs (received, lost before delivery). Not part of ``make test``.

    python benchmarks/soak.py [--seconds 600] [--pipeline] [--load]

``--load`` keeps one core busy with another process for the whole run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

import accounting  # noqa: E402
from ros_harness import RosContext, RosProcess, isolate_environment  # noqa: E402

WARM_UP = 30.0  # s of wall time before the first RSS sample (imports, JIT, DDS discovery)


def _node_pid(proc: RosProcess) -> int:
    """The node's own process: `ros2 run` execs it (real ros2 starts it as a child)."""
    children = subprocess.run(['pgrep', '-P', str(proc.proc.pid)], capture_output=True,
                              text=True, check=False).stdout.split()
    return int(children[0]) if children else proc.proc.pid


def _rss_mb(pid: int) -> float:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f'no VmRSS for {pid}')


def main() -> int:
    """Run the soak and print the table; returns 1 when a process died or grew > 20 MB."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=600.0, help='sim (= wall) seconds')
    parser.add_argument('--pipeline', action='store_true', help='needle_pipeline, one process')
    parser.add_argument('--load', action='store_true', help='keep one core busy meanwhile')
    args = parser.parse_args()
    isolate_environment()
    share = ROOT / 'install/needle_force_estimator/share/needle_force_estimator/config'
    params = ['-p', 'use_sim_time:=true', '--params-file', str(share / 'paper_case1.yaml')]
    stages = ['needle_pipeline'] if args.pipeline else [
        'velocity_observer', 'friction_estimator', 'cutting_estimator']
    bag = Path(tempfile.mkdtemp(prefix='soak-')) / 'soak'
    busy = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if args.load else None
    procs = [RosProcess('needle_force_estimator', 'bag_recorder',
                        ['-o', str(bag), '-e', '^/needle/'], ros_args=['-p',
                                                                      'use_sim_time:=true'])]
    procs += [RosProcess('needle_force_estimator', exe, ros_args=params) for exe in stages]
    frequency = 0.2
    sim_args = ['-p', 'use_sim_time:=true', '-p', 'preset:=gellan_a_needle_a',
                '-p', f'profile.frequency:={frequency}', '-p', 'profile.amplitude:=0.01',
                '-p', f'profile.cycles:={max(1.0, args.seconds * frequency):g}',
                '-p', 'real_time_factor:=1.0', '-p', 'wait_for_subscribers:=2',
                '-p', 'start_delay:=0.5']
    rss: dict[str, list[float]] = {}
    try:
        with RosContext() as ros:
            node = ros.node('soak_watch')
            ros.spin_until(lambda: node.count_subscribers('/needle/joint_states') >= 2, 60.0)
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=sim_args)
        procs.append(sim)
        pids = {proc.cmd[3]: _node_pid(proc) for proc in procs}
        started = time.monotonic()
        next_sample = started + WARM_UP
        while sim.returncode is None:
            time.sleep(1.0)
            if time.monotonic() >= next_sample:
                for name, pid in pids.items():
                    try:
                        rss.setdefault(name, []).append(_rss_mb(pid))
                    except (OSError, RuntimeError):
                        pass
                next_sample += 10.0
        elapsed = time.monotonic() - started
    finally:
        for proc in reversed(procs):
            proc.stop(timeout=60.0)
        if busy is not None:
            busy.kill()
    published = accounting.sim_published(procs[-1].output())
    print(f'soak: {published[0]:.0f} s simulated in {elapsed:.0f} s wall, {published[1]} joint '
          f'samples published; {"needle_pipeline" if args.pipeline else "three processes"}'
          f'{", one core busy" if args.load else ""}')
    print(f'{"process":22s} {"RSS start":>10s} {"RSS end":>10s} {"growth":>8s}  inputs')
    failed = False
    for proc in procs:
        name = proc.cmd[3]
        samples = rss.get(name, [float('nan')])
        growth = samples[-1] - samples[0]
        failed |= growth > 20.0 or (proc is not procs[-1] and proc.returncode not in (0, None))
        inputs = '; '.join(f'{topic} {acc.received} received, {acc.lost} lost'
                           f' ({100 * acc.lost / max(1, acc.received + acc.lost):.3f} %)'
                           for topic, acc in accounting.inputs(proc.output()).items())
        print(f'{name:22s} {samples[0]:8.1f} MB {samples[-1]:8.1f} MB {growth:+6.1f} MB  '
              f'{inputs}')
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
