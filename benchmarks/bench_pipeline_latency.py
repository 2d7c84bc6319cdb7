"""Live pipeline latency and loss at 1 kHz: robot_sim (real time, ROS-time stamps) -> estimators.

For every estimate the latency is (receive time - header stamp): the stamp is the joint or wrench
sample's, taken on the same clock when the simulator published it, so it includes the robot_sim
publish, one or three rclpy hops and the estimator's work. Prints p50/p99/max per topic and the
samples lost, for the three separate processes and for needle_pipeline.

    python benchmarks/bench_pipeline_latency.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))

from ros_harness import RosContext, RosProcess, isolate_environment, reliable_qos  # noqa: E402


def measure(stages: list[str], seconds: float) -> None:
    from needle_msgs.msg import CuttingForce, VelocityEstimate
    with RosContext() as ros:
        node = ros.node('latency_probe', namespace='needle')
        latency: dict[str, list[float]] = {'velocity': [], 'cutting_force': []}

        def record(topic: str, msg) -> None:
            now = node.get_clock().now().nanoseconds
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            latency[topic].append((now - stamp) * 1e-6)

        node.create_subscription(VelocityEstimate, 'velocity',
                                 lambda m: record('velocity', m), reliable_qos(10000))
        node.create_subscription(CuttingForce, 'cutting_force',
                                 lambda m: record('cutting_force', m), reliable_qos(10000))
        procs = [RosProcess('needle_force_estimator', exe) for exe in stages]
        # this probe sees the estimators' publishers before the robot starts
        ros.spin_until(lambda: all(node.count_publishers(f'/needle/{t}') >= 1
                                   for t in ('velocity', 'cutting_force')), 60.0)
        ros.spin_for(1.0)
        sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            '-p', 'preset:=porcine_tissue', '-p', 'profile.depth:=0.05',
            '-p', f'profile.speed:={0.05 / max(seconds - 2.0, 1.0)}',
            '-p', 'profile.hold_time:=0.0', '-p', 'profile.retract:=false',
            '-p', 'wait_for_subscribers:=1', '-p', 'start_delay:=0.5'])
        procs.append(sim)
        try:
            ros.spin_until(lambda: sim.returncode is not None, 120.0 + seconds)
            ros.spin_for(1.0)
            published = int(sim.output().split('joint samples published')[0].split()[-1])
        finally:
            for proc in procs:
                proc.stop()
    print(f'{" + ".join(stages)}: {published} joint samples published')
    for topic, values in latency.items():
        expected = published if topic == 'velocity' else published // 5
        arr = np.array(values)
        lost = expected - arr.size
        print(f'  {topic:<14} received {arr.size:>6} (lost {lost}, {100 * lost / expected:.1f} %)'
              f'  latency p50 {np.percentile(arr, 50):6.2f} ms  p99 {np.percentile(arr, 99):6.2f}'
              f' ms  max {arr.max():6.2f} ms')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    args = parser.parse_args()
    isolate_environment()
    measure(['needle_pipeline'], args.seconds)
    measure(['velocity_observer', 'friction_estimator', 'cutting_estimator'], args.seconds)


if __name__ == '__main__':
    main()
