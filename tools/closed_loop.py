"""Closed-loop insertions, live: robot_sim (commanded) -> needle_pipeline -> insertion_controller.

One :func:`insert_until_puncture` run starts the three processes (``ros2 run``), waits for the
estimates, sends the Insert goal "stop after the first puncture" at one speed and measures, on
the simulator's truth and the robot's reference (both stamped with simulated time, which runs
at real time), what happened after the true rupture:

- detection: the true rupture (the truth's layer index steps) -> the cutting estimate that
  counts the puncture (its wrench sample's stamp);
- command: that estimate -> the robot's reference starting to slow (``joint_commands``): the
  estimate's publication, the controller, the command's hop and the robot's next block; of it,
  ``latency`` is the estimate's age when the controller sent the zero velocity (its stamp on the
  controller's clock minus the estimate's stamp: the robot's publication, the pipeline, the
  controller), the rest the robot's wait for its next block of steps (the robot stamps ROS
  time at its start plus simulated time: after a late restart of its real-time schedule its
  stamps trail the wall clock, and ``latency`` reads that much too long);
- stopping: the reference slowing -> the needle at rest (the truth's needle velocity below
  0.1 mm/s): deceleration at the acceleration limit and the servo settling against the tissue;

with the needle's travel over each. Used by ``tools/demo.py --closed-loop`` (one run per speed)
and ``benchmarks/bench_reaction.py`` (several).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ros_harness import RosContext, RosProcess, reliable_qos

#: The truth's needle speed below which the needle is at rest [m/s].
REST_SPEED = 1e-4
#: Where the tip waits before the goal: this far outside the tissue [m].
START_DEPTH = -0.002


class Reaction(NamedTuple):
    """One insertion's reaction to the first true rupture (times [s], travels [m]).

    Attributes:
        speed: the goal's speed [m/s].
        reason: the result's REASON_* name; message: its text.
        detection, command, stopping: the three delays (module docstring); total = their sum.
        latency: the part of ``command`` until the controller sent the stop (module docstring).
        travel_detection, travel_command, travel_stopping: the needle's travel over each.
        rupture_depth: true tip depth at the rupture; rest_depth: at rest.
        result_time_to_rest: what the action result says (its own estimate of rest).

    """

    speed: float
    reason: str
    message: str
    detection: float
    command: float
    stopping: float
    latency: float
    travel_detection: float
    travel_command: float
    travel_stopping: float
    rupture_depth: float
    rest_depth: float
    result_time_to_rest: float

    @property
    def total(self) -> float:
        """Rupture to rest [s]."""
        return self.detection + self.command + self.stopping

    @property
    def travel(self) -> float:
        """Needle travel from the rupture to rest [m]."""
        return self.rest_depth - self.rupture_depth


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def insert_until_puncture(speed: float, *, preset: str = 'porcine_tissue',
                          params: Path, seed: int = 0, record: Path | None = None,
                          log_dir: Path | None = None, timeout: float = 120.0) -> Reaction:
    """One live run (see the module docstring); raises RuntimeError when a step fails."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.action import ActionClient
    from sensor_msgs.msg import JointState

    from needle_msgs.action import Insert
    from needle_msgs.msg import CuttingForce, InsertionTruth

    procs: list[RosProcess] = []
    try:
        if record is not None:
            procs.append(RosProcess('needle_force_estimator', 'bag_recorder',
                                    ['-o', str(record), '-e', '^/needle/'], log_dir=log_dir))
        procs.append(RosProcess('needle_force_estimator', 'needle_pipeline',
                                ros_args=['--params-file', str(params)], log_dir=log_dir))
        procs.append(RosProcess('needle_force_estimator', 'insertion_controller',
                                log_dir=log_dir))
        procs.append(RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            '-p', f'preset:={preset}', '-p', 'profile:=commanded',
            '-p', f'profile.start_depth:={START_DEPTH}', '-p', 'start_delay:=0.5',
            '-p', f'seed:={seed}',
            '-p', f'wait_for_subscribers:={2 if record is not None else 1}'], log_dir=log_dir))
        with RosContext() as ros:
            node = ros.node('closed_loop_probe')
            truth: list[tuple[float, float, int, float]] = []
            cutting: list[tuple[float, int]] = []
            reference: list[tuple[float, float]] = []
            commands: list[tuple[float, float]] = []
            node.create_subscription(
                InsertionTruth, '/needle/sim/truth', lambda m: truth.append(
                    (_stamp(m), m.tip_depth, m.layer, m.needle_velocity)), reliable_qos())
            node.create_subscription(
                CuttingForce, '/needle/cutting_force', lambda m: cutting.append(
                    (_stamp(m), m.puncture_count)), reliable_qos())
            node.create_subscription(
                JointState, '/needle/joint_commands', lambda m: reference.append(
                    (_stamp(m), m.velocity[2])), reliable_qos())
            node.create_subscription(
                TwistStamped, '/needle/insertion_velocity', lambda m: commands.append(
                    (_stamp(m), m.twist.linear.z)), reliable_qos())
            client = ActionClient(node, Insert, '/needle/insert')
            if not client.wait_for_server(timeout_sec=30.0):
                raise RuntimeError('no /needle/insert action server')
            # the estimates flow (the tare needs the needle at rest outside: 50 samples)
            if not ros.spin_until(lambda: len(cutting) >= 100, 60.0):
                raise RuntimeError('no cutting-force estimates within 60 s')
            goal = Insert.Goal(speed=speed, stop_after_punctures=1, max_travel=0.06)
            result = run_goal(ros, client, goal, timeout=timeout,
                              log=lambda: procs[-2].output())
            settled = _stamp_of_last(truth) + 0.2
            ros.spin_until(lambda: _stamp_of_last(truth) > settled, 5.0)
            client.destroy()
            return _reaction(speed, result, truth, cutting, reference, commands)
    finally:
        for proc in reversed(procs):
            proc.stop(timeout=30.0)


def run_goal(ros: RosContext, client: Any, goal: Any, *, timeout: float = 120.0,
             attempts: int = 10, log: Any = None) -> Any:
    """Send an Insert ``goal`` and wait for its result (the result message).

    Sent again while the controller rejects it because it has not discovered the robot yet, and
    while the result is ROBOT_NOT_FOLLOWING (the needle barely moved): DDS matches the two ends of
    a topic separately, and on a busy machine the robot may take a second or two to match the
    controller's commands after the controller matched it (the goal stops safely meanwhile).
    """
    from needle_msgs.action import Insert

    for _attempt in range(attempts):
        sent = client.send_goal_async(goal)
        if not ros.spin_until(sent.done, 10.0):
            raise RuntimeError('no answer to the Insert goal within 10 s')
        if not sent.result().accepted:
            ros.spin_for(0.5)
            continue
        result_future = sent.result().get_result_async()
        if not ros.spin_until(result_future.done, timeout):
            raise RuntimeError(f'no Insert result within {timeout:g} s')
        result = result_future.result().result
        if result.reason != Insert.Result.REASON_ROBOT_NOT_FOLLOWING:
            return result
        ros.spin_for(0.5)
    lines = (log() if log is not None else '').strip().splitlines()
    raise RuntimeError(f'the Insert goal did not run in {attempts} attempts: '
                       + (lines[-1] if lines else ''))


def _stamp_of_last(samples: Sequence[tuple[Any, ...]]) -> float:
    return samples[-1][0] if samples else -math.inf


def _reaction(speed: float, result: Any, truth: list[tuple[float, float, int, float]],
              cutting: list[tuple[float, int]], reference: list[tuple[float, float]],
              commands: list[tuple[float, float]]) -> Reaction:
    from needle_msgs.action import Insert

    reasons = {getattr(Insert.Result, n): n[len('REASON_'):] for n in dir(Insert.Result)
               if n.startswith('REASON_')}
    reason = reasons.get(result.reason, str(result.reason))
    t_truth = np.array(truth)
    ruptures = np.flatnonzero(np.diff(t_truth[:, 2]) > 0) + 1
    if ruptures.size == 0:
        raise RuntimeError(f'no true rupture in the run (result {reason}: {result.message})')
    t_rupture, depth_rupture = t_truth[ruptures[0], 0], t_truth[ruptures[0], 1]
    counted = [t for t, count in cutting if count >= 1]
    if not counted:
        raise RuntimeError(f'no puncture detected (result {reason}: {result.message})')
    t_detect = counted[0]
    t_ref = np.array(reference)
    full = t_ref[:, 1].max()
    slowing = t_ref[(t_ref[:, 0] > t_detect) & (t_ref[:, 1] < full - 1e-9), 0]
    t_command = slowing[0] if slowing.size else math.nan
    zeros = [t for t, v in commands if v == 0.0 and t > t_detect]
    latency = zeros[0] - t_detect if zeros else math.nan
    resting = t_truth[(t_truth[:, 0] > t_command) & (np.abs(t_truth[:, 3]) < REST_SPEED)]
    t_rest, depth_rest = (resting[0, 0], resting[0, 1]) if resting.size else (math.nan,
                                                                               math.nan)

    def depth_at(t: float) -> float:
        return float(np.interp(t, t_truth[:, 0], t_truth[:, 1]))

    return Reaction(speed, reason, result.message, t_detect - t_rupture, t_command - t_detect,
                    t_rest - t_command, latency, depth_at(t_detect) - depth_rupture,
                    depth_at(t_command) - depth_at(t_detect), depth_rest - depth_at(t_command),
                    depth_rupture, depth_rest, result.time_to_rest)


def table(reactions: Sequence[Reaction]) -> str:
    """Median and worst per speed: delays [ms] and travels [mm] from the true rupture."""
    lines = [f'{"speed":>10} {"runs":>4} | {"detection":>17} {"command":>17} '
             f'{"(of it: latency)":>17} {"stopping":>17} {"rupture->rest":>17} | '
             f'{"travel to rest":>17}',
             f'{"[mm/s]":>10} {"":>4} | {"ms, median/worst":>17} {"":>17} {"":>17} {"":>17} '
             f'{"":>17} | {"mm, median/worst":>17}']
    for speed in sorted({r.speed for r in reactions}):
        runs = [r for r in reactions if r.speed == speed]

        def cell(values: Sequence[float], scale: float, digits: int = 0) -> str:
            arr = np.asarray(values) * scale
            return f'{np.median(arr):8.{digits}f}/{np.max(arr):<8.{digits}f}'

        lines.append(
            f'{speed * 1e3:>10.2f} {len(runs):>4} | {cell([r.detection for r in runs], 1e3)} '
            f'{cell([r.command for r in runs], 1e3)} {cell([r.latency for r in runs], 1e3, 1)} '
            f'{cell([r.stopping for r in runs], 1e3)} '
            f'{cell([r.total for r in runs], 1e3)} | {cell([r.travel for r in runs], 1e3, 2)}')
    return '\n'.join(lines)
