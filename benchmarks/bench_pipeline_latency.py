"""Live pipeline latency and loss at 1 kHz: robot_sim (real time, ROS-time stamps) -> estimators.

For every estimate the latency is (receive time - header stamp): the stamp is the joint or wrench
sample's, taken on the same clock when the simulator published it, so it includes the robot_sim
publish, one or three rclpy hops and the estimator's work; the robot's samples are timed
too (one hop, no estimator: what the middleware alone takes). Prints p50/p99/max per topic and the
samples lost (at this probe, and as each node accounts for its inputs: lost before delivery) and
each estimator process's CPU time per joint sample, for the three separate processes and for
needle_pipeline; ``--runs N`` repeats each N times and prints the spread (min / median / max of
every figure), ``--load`` keeps one core
busy with another process for the whole run, ``--rt-priority N`` runs the estimator processes
under ``chrt -f N`` (SCHED_FIFO: a deployment's priority hint; needs CAP_SYS_NICE or root).

    python benchmarks/bench_pipeline_latency.py [--seconds 10] [--runs 5] [--load]
        [--only needle_pipeline|separate] [--rt-priority N] [--param NAME:=VALUE]
"""

from __future__ import annotations

import argparse
import gc
import re
import struct
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

import accounting  # noqa: E402
from ros_harness import RosContext, RosProcess, isolate_environment, reliable_qos  # noqa: E402

STAMP = struct.Struct('<iI')  # header stamp after the 4-byte CDR encapsulation header
STALL_MS = 20.0  # a latency past this is located in the run (printed)
#: Topics this probe times: the estimates, and the robot's samples (one hop, no estimator)
TOPICS = ('velocity', 'cutting_force', 'joint_states', 'wrench')
RATE_DIVIDER = {'cutting_force': 5, 'wrench': 5}  # one wrench sample per 5 joint samples


def measure(stages: list[str], seconds: float, prefix: str | None = None,
            params: Sequence[str] = ()
            ) -> dict[str, float]:
    """One run; prints its lines and returns p99 [ms] and loss [%] per topic and per node."""
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    from needle_common.ros_support import sensor_qos
    from needle_msgs.msg import CuttingForce, VelocityEstimate
    with RosContext() as ros:
        node = ros.node('latency_probe', namespace='needle')
        latency: dict[str, list[float]] = {topic: [] for topic in TOPICS}
        stamps: dict[str, list[int]] = {topic: [] for topic in TOPICS}

        clock = node.get_clock()

        def record(topic: str, data: bytes) -> None:
            # the stamp straight from the CDR bytes: this probe takes a few microseconds per
            # message instead of rclpy's message conversion (it shares the cores it measures)
            sec, nanosec = STAMP.unpack_from(data, 4)
            stamp = sec * 1_000_000_000 + nanosec
            latency[topic].append((clock.now().nanoseconds - stamp) * 1e-6)
            stamps[topic].append(stamp)

        for topic, msg_type in (('velocity', VelocityEstimate), ('cutting_force', CuttingForce)):
            node.create_subscription(msg_type, topic, lambda m, t=topic: record(t, m),
                                     reliable_qos(10000), raw=True)
        # the robot's samples too (sensor QoS, as the estimators read them): the robot waits
        # for this probe's match before its first step, so discovery is over when the run starts.
        # Seen: a run begun before this probe had discovered robot_sim held every estimate for
        # ~330 ms at this probe until it had (5 of 29 runs); the estimators were on time
        for topic, msg_type in (('joint_states', JointState), ('wrench', WrenchStamped)):
            node.create_subscription(msg_type, topic, lambda m, t=topic: record(t, m),
                                     sensor_qos(10000), raw=True)
        procs: list[RosProcess] = []
        try:  # every process started is stopped, whatever happens on the way
            procs += [RosProcess('needle_force_estimator', exe, prefix=prefix,
                                 ros_args=[a for p in params for a in ('-p', p)])
                      for exe in stages]
            # this probe sees the estimators' publishers before the robot starts
            ros.spin_until(lambda: all(node.count_publishers(f'/needle/{t}') >= 1
                                       for t in ('velocity', 'cutting_force')), 60.0)
            started = {exe: cpu_seconds(proc.proc.pid) for exe, proc in zip(stages, procs,
                                                                              strict=False)}
            sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
                '-p', 'preset:=porcine_tissue', '-p', 'profile.depth:=0.05',
                '-p', f'profile.speed:={0.05 / max(seconds - 2.0, 1.0)}',
                '-p', 'profile.hold_time:=0.0', '-p', 'profile.retract:=false',
                '-p', 'wait_for_subscribers:=2', '-p', 'start_delay:=0.5'])  # stage + probe
            procs.append(sim)
            # this probe is the measuring instrument: a full collection of its heap (~30 ms,
            # seen mid-run) would show up as the pipeline's latency. Nothing it allocates
            # meanwhile is cyclic, so the collector waits until the run is over.
            gc.collect()
            gc.freeze()
            gc.disable()
            ros.spin_until(lambda: sim.returncode is not None, 120.0 + seconds)
            ros.spin_for(1.0)
            if sim.returncode != 0 or 'joint samples published' not in sim.output():
                tail = sim.output().strip().splitlines()[-5:]
                print(f'{" + ".join(stages)}: robot_sim failed ({sim.returncode}), run skipped:'
                      + ''.join(f'\n    {line}' for line in tail))
                return {}
            published = accounting.sim_published(sim.output())[1]
            cpu = {exe: cpu_seconds(proc.proc.pid) - started[exe]
                   for exe, proc in zip(stages, procs, strict=False)}
        finally:
            gc.enable()
            gc.unfreeze()
            for proc in procs:
                proc.stop()
    print(f'{" + ".join(stages)}: {published} joint samples published')
    figures: dict[str, float] = {}
    # robot_sim keeps its stamps continuous when it falls behind its real-time schedule (it
    # goes on from then): every later sample's latency carries that lag, which is the robot's
    # stall, not the estimators' latency. Said, and kept as a figure of the run.
    behind = [int(ms) for ms in re.findall(r'(\d+) ms behind the real-time schedule',
                                           sim.output())]
    figures['robot_sim behind schedule [ms]'] = float(sum(behind))
    if behind:
        where = re.findall(r'behind the real-time schedule at ([0-9.]+) s', sim.output())
        print(f'  robot_sim fell {sum(behind)} ms behind its real-time schedule ({len(behind)} '
              f'times, at {", ".join(where)} s simulated): the latencies after it include that')
    begin = min((times[0] for times in stamps.values() if times), default=0)
    for topic, values in latency.items():
        expected = published // RATE_DIVIDER.get(topic, 1)
        arr = np.array(values)
        lost = expected - arr.size
        figures[f'{topic} lost at probe [%]'] = 100 * lost / expected
        if not arr.size:
            figures[f'{topic} p50 [ms]'] = figures[f'{topic} p99 [ms]'] = float('nan')
            print(f'  {topic:<14} received none of {expected}')
            continue
        p99 = float(np.percentile(arr, 99))
        figures[f'{topic} p50 [ms]'] = float(np.percentile(arr, 50))
        figures[f'{topic} p99 [ms]'] = p99
        print(f'  {topic:<14} received {arr.size:>6} (lost {lost}, {100 * lost / expected:.1f} %)'
              f'  latency p50 {np.percentile(arr, 50):6.2f} ms  p99 {p99:6.2f}'
              f' ms  max {arr.max():6.2f} ms')
        late = np.flatnonzero(arr > STALL_MS)
        if late.size:
            # where in the run: a stall at the probe, in the estimators or in the robot (its
            # joint samples late too) shows apart
            at = (np.array(stamps[topic]) - begin) * 1e-9
            print(f'    {late.size} messages over {STALL_MS:.0f} ms late, stamped '
                  f'{at[late[0]]:.3f}-{at[late[-1]]:.3f} s into the run')
    for exe, seconds_used in cpu.items():
        # CPU time of the process from the robot's start (the node's start-up excluded) per
        # joint sample: unlike latency, hardly changed by what else runs on the machine
        per_sample = 1e6 * seconds_used / max(1, published)
        figures[f'{exe} CPU per joint sample [us]'] = per_sample
        print(f'  {exe}: {seconds_used:.2f} s CPU, {per_sample:.0f} us per joint sample')
    for exe, proc in zip(stages, procs, strict=False):
        # what a node dropped on purpose (counted, e.g. a wrench sample whose estimate never
        # came within max_wait) is not transport loss: said apart
        dropped = re.findall(r'(\d+) samples dropped \((.*)\)', proc.output())
        if dropped:
            print(f'  {exe} dropped {dropped[-1][0]} samples ({dropped[-1][1]})')
        for topic, account in accounting.inputs(proc.output()).items():
            share = 100 * account.lost / max(1, account.received + account.lost)
            figures[f'{exe} {topic} lost [%]'] = share
            print(f'  {exe} input {topic}: {account.received} received, '
                  f'{account.lost} lost before delivery ({share:.2f} %)')
    return figures


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a running process [s] (Linux /proc)."""
    import os
    try:
        with open(f'/proc/{pid}/stat') as stat:
            fields = stat.read().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def spread(name: str, runs: list[dict[str, float]]) -> None:
    """Min / median / max of every figure over the runs."""
    print(f'{name}: {len(runs)} runs (min / median / max)')
    for key in runs[0]:
        values = np.array([run.get(key, np.nan) for run in runs])
        print(f'  {key:<48} {np.nanmin(values):7.2f} {np.nanmedian(values):7.2f} '
              f'{np.nanmax(values):7.2f}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--runs', type=int, default=1)
    parser.add_argument('--load', action='store_true', help='keep one core busy meanwhile')
    parser.add_argument('--only', choices=('needle_pipeline', 'separate'),
                        help='measure one of the two set-ups only')
    parser.add_argument('--rt-priority', type=int, metavar='N',
                        help='run the estimators under chrt -f N (SCHED_FIFO)')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='a parameter for every estimator process (e.g. '
                             'friction.tissue_search:=rigid for needle_pipeline)')
    args = parser.parse_args()
    prefix = f'chrt -f {args.rt_priority}' if args.rt_priority else None
    isolate_environment()
    busy = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if args.load else None
    try:
        setups = {'needle_pipeline': ['needle_pipeline'],
                  'separate': ['velocity_observer', 'friction_estimator', 'cutting_estimator']}
        for name, stages in setups.items():
            if args.only not in (None, name):
                continue
            runs = [run for run in (measure(stages, args.seconds, prefix, args.param)
                                    for _ in range(args.runs)) if run]
            if args.runs > 1 and runs:
                label = (' + '.join(stages) + (' (one core busy)' if args.load else '')
                         + (f' ({prefix})' if prefix else ''))
                spread(label, runs)
                kept = [run for run in runs if not run['robot_sim behind schedule [ms]']]
                if 0 < len(kept) < len(runs):
                    spread(f'{label}, the runs robot_sim kept its schedule in', kept)
    finally:
        if busy is not None:
            busy.kill()


if __name__ == '__main__':
    main()
