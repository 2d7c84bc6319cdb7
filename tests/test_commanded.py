"""The commanded robot and the Insert action, as real processes over DDS.

robot_sim ``profile:=commanded`` (porcine_tissue) -> needle_pipeline -> insertion_controller,
one set of processes for the module (after the first test, which runs a robot playing a
profile); the tests drive them in file order from where the previous one left the needle
(outside the tissue, then into it, then out again with a trajectory).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from needle_msgs.action import Insert
from needle_msgs.msg import InsertionStatus, InsertionTruth

from ros_harness import RosContext, RosProcess, reliable_qos

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tools'))
import closed_loop  # noqa: E402

INSERTION = 2
PARAMS = ['--params-file']


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _share_config(name: str) -> str:
    from ament_index_python.packages import get_package_share_directory
    return str(Path(get_package_share_directory('needle_force_estimator'), 'config', name))


class Rig:
    """The processes and a probe node: truth, reference, status, diagnostics.

    The needle's position is the truth's (200 Hz, the true position, not the encoder's): a
    probe taking the 1 kHz joint states in Python falls seconds behind on a busy machine.
    """

    def __init__(self, ros: RosContext, procs: list[RosProcess]) -> None:
        self.ros = ros
        self.procs = procs
        self.node = ros.node('commanded_probe', namespace='needle')
        self.truth: list[Any] = []
        self.reference: list[Any] = []
        self.status: list[Any] = []
        self.diagnostics: dict[str, str] = {}
        qos = reliable_qos(20000)
        self.node.create_subscription(InsertionTruth, 'sim/truth', self.truth.append, qos)
        self.node.create_subscription(JointState, 'joint_commands', self.reference.append, qos)
        self.node.create_subscription(InsertionStatus, 'insertion/status', self.status.append,
                                      qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)
        self.trajectory_pub = self.node.create_publisher(JointTrajectory, 'joint_trajectory',
                                                         reliable_qos(10))
        self.velocity_pub = self.node.create_publisher(TwistStamped, 'insertion_velocity',
                                                       reliable_qos(10))
        self.client = ActionClient(self.node, Insert, 'insert')
        self.bag = Path()

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if 'robot_sim' in status.name:
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    @property
    def surface_offset(self) -> float:
        """needle_insertion joint - true tip depth (the preset's tissue.surface_offset)."""
        return float(self.reference[0].position[INSERTION] - self.truth[0].tip_depth)

    def position(self) -> float:
        """The needle_insertion joint's true position [m]."""
        return float(self.truth[-1].tip_depth) + self.surface_offset

    def counted(self, key: str) -> int:
        return int(self.diagnostics.get(f'commands: {key}', '-1'))

    def wait_counted(self, key: str, at_least: int, timeout: float = 10.0) -> int:
        self.ros.spin_until(lambda: self.counted(key) >= at_least, timeout)
        return self.counted(key)

    def send_goal(self, goal: Insert.Goal, timeout: float = 20.0) -> Any:
        """Send ``goal`` (again while the controller has not discovered the robot yet)."""
        deadline = time.monotonic() + timeout
        assert self.ros.spin_until(self.client.server_is_ready, 60.0), 'no Insert server'
        unanswered = 0
        while True:
            sent = self.client.send_goal_async(goal)
            if not self.ros.spin_until(sent.done, 10.0):
                # a request sent while the server is being matched can be lost (seen in a
                # clean-clone run: the rig's first goal, no answer in 10 s): send it again
                unanswered += 1
                assert unanswered < 3, 'no answer to the goal'
                continue
            handle = sent.result()
            if handle.accepted or time.monotonic() > deadline:
                return handle
            self.ros.spin_for(0.5)

    def result(self, handle: Any, timeout: float = 60.0) -> Any:
        future = handle.get_result_async()
        assert self.ros.spin_until(future.done, timeout), 'no result'
        return future.result()

    def still(self, seconds: float = 0.2) -> bool:
        """The needle did not move over the last ``seconds`` of the truth (within 1 um)."""
        end = _stamp(self.truth[-1])
        recent = [m.tip_depth for m in self.truth if _stamp(m) > end - seconds]
        return len(recent) > 10 and max(recent) - min(recent) < 1e-6


@pytest.fixture(scope='module')
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Rig]:
    bag = tmp_path_factory.mktemp('commanded') / 'run'
    procs = [
        RosProcess('needle_force_estimator', 'bag_recorder', ['-o', str(bag), '-e', '^/needle/']),
        RosProcess('needle_force_estimator', 'needle_pipeline',
                   ros_args=['--params-file', _share_config('porcine_tissue.yaml')]),
        # a pause of the estimates over estimate_timeout (0.25 s) ends a goal; on a busy core
        # a goal once did not move the needle for 10 s: the rig allows a 1 s pause
        RosProcess('needle_force_estimator', 'insertion_controller',
                   ros_args=['-p', 'estimate_timeout:=1.0']),
        RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            '-p', 'preset:=porcine_tissue', '-p', 'profile:=commanded',
            '-p', f'profile.start_depth:={closed_loop.START_DEPTH}',
            '-p', 'start_delay:=0.5', '-p', 'wait_for_subscribers:=2'])]  # recorder, pipeline
    try:
        with RosContext() as ros:
            rig = Rig(ros, procs)
            rig.bag = bag
            assert ros.spin_until(lambda: len(rig.truth) > 100 and rig.reference
                                  and rig.diagnostics, 90.0), (
                procs[-1].output()[-2000:])
            try:
                yield rig
            finally:
                # else its node stays on the graph for the rest of the run (a later test's
                # `ros2 topic list` found its /needle/insert/_action topics and returned
                # before the node that test had started was discovered)
                rig.client.destroy()
    finally:
        for proc in reversed(procs):
            proc.stop()


def test_a_goal_for_a_robot_playing_a_profile_is_rejected(ros: RosContext) -> None:
    procs = [RosProcess('needle_force_estimator', 'insertion_controller'),
             RosProcess('needle_force_estimator', 'needle_pipeline',
                        ros_args=['--params-file', _share_config('porcine_tissue.yaml')]),
             RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
                 '-p', 'preset:=porcine_tissue', '-p', 'profile.hold_time:=30.0',
                 '-p', 'start_delay:=0.5', '-p', 'wait_for_subscribers:=1'])]
    try:
        node = ros.node('profile_probe', namespace='needle')
        got: list[Any] = []
        node.create_subscription(InsertionStatus, 'insertion/status', got.append, 10)
        cutting: list[Any] = []
        from needle_msgs.msg import CuttingForce
        node.create_subscription(CuttingForce, 'cutting_force', cutting.append, reliable_qos())
        assert ros.spin_until(lambda: len(cutting) > 50, 90.0), procs[2].output()[-2000:]
        client = ActionClient(node, Insert, 'insert')
        assert client.wait_for_server(timeout_sec=10.0)
        sent = client.send_goal_async(Insert.Goal(speed=0.01, stop_after_punctures=1))
        assert ros.spin_until(sent.done, 10.0)
        assert not sent.result().accepted
        assert 'no robot subscribes to /needle/insertion_velocity' in procs[0].output()
        assert not got  # nothing was commanded
        client.destroy()  # else its node stays on the graph after the test
    finally:
        for proc in procs:
            proc.stop()


def test_bad_goals_are_rejected(rig: Rig) -> None:
    handle = rig.send_goal(Insert.Goal(speed=0.5, stop_after_punctures=1), timeout=0.0)
    assert not handle.accepted
    handle = rig.send_goal(Insert.Goal(speed=math.nan), timeout=0.0)
    assert not handle.accepted
    log = rig.procs[2].output()
    assert 'Insert goal rejected: speed 0.5 m/s must be in (0, 0.03]' in log
    assert 'not finite' in log


def test_cancel_stops_the_needle(rig: Rig) -> None:
    start = rig.position()
    handle = rig.send_goal(Insert.Goal(speed=0.01, depth=0.05))
    assert handle.accepted, rig.procs[2].output()[-1000:]
    # (a liveness bound: with one core busy the needle once had not moved 2 mm in 10 s,
    # the controller running the goal throughout)
    assert rig.ros.spin_until(lambda: rig.position() > start + 0.002, 30.0), (
        rig.position() - start, [m.event for m in rig.status], rig.procs[2].output()[-3000:],
        rig.procs[3].output()[-2000:])
    cancel = handle.cancel_goal_async()
    assert rig.ros.spin_until(cancel.done, 10.0)
    response = rig.result(handle)
    assert response.status == GoalStatus.STATUS_CANCELED
    assert response.result.reason == Insert.Result.REASON_CANCELED
    assert math.isfinite(response.result.rest_position), response.result
    rig.ros.spin_for(0.3)
    assert rig.still(), 'the needle still moves after the cancel'
    assert rig.position() < start + 0.01  # stopped on the way, not at the goal's depth
    events = [m.event for m in rig.status]
    assert InsertionStatus.EVENT_START in events and InsertionStatus.EVENT_STOP in events


def test_a_new_goal_preempts_the_running_one(rig: Rig) -> None:
    start = rig.position()
    first = rig.send_goal(Insert.Goal(speed=0.01, depth=0.05))
    assert first.accepted
    assert rig.ros.spin_until(lambda: rig.position() > start + 0.001, 30.0)
    second = rig.send_goal(Insert.Goal(speed=0.005, timeout=0.3))
    assert second.accepted
    preempted = rig.result(first)
    assert preempted.status == GoalStatus.STATUS_ABORTED
    assert preempted.result.reason == Insert.Result.REASON_PREEMPTED
    finished = rig.result(second)
    assert finished.status == GoalStatus.STATUS_SUCCEEDED
    assert finished.result.reason == Insert.Result.REASON_TIMEOUT, finished.result
    rig.ros.spin_for(0.3)
    assert rig.still()
    # the second goal drove on at its own speed: 5 mm/s for 0.3 s after the first's travel
    assert 0.001 + 0.001 < rig.position() - start < 0.006


def test_insert_stops_after_the_first_puncture(rig: Rig) -> None:
    handle = rig.send_goal(Insert.Goal(speed=0.0127, stop_after_punctures=1, max_travel=0.05))
    assert handle.accepted
    response = rig.result(handle)
    result = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED, result
    assert result.reason == Insert.Result.REASON_PUNCTURE and result.puncture_count == 1
    rig.ros.spin_for(0.3)
    truth = np.array([(_stamp(m), m.tip_depth, m.layer, m.needle_velocity)
                      for m in rig.truth])
    ruptures = np.flatnonzero(np.diff(truth[:, 2]) > 0) + 1
    assert ruptures.size == 1, 'one true rupture (the surface)'
    rupture_depth = truth[ruptures[0], 1]
    rest_depth = truth[-1, 1]
    assert abs(truth[-1, 3]) < closed_loop.REST_SPEED
    # stopped within a few millimetres past the true rupture (measured: ~0.1 mm at 12.7 mm/s)
    assert 0.0 <= rest_depth - rupture_depth < 0.003, (rupture_depth, rest_depth)
    assert result.rest_position == pytest.approx(rig.position(), abs=2e-5)


def test_a_trajectory_is_followed_within_the_servo_error(rig: Rig) -> None:
    start = rig.position()
    since = _stamp(rig.reference[-1])
    msg = JointTrajectory(joint_names=['needle_insertion', 'needle_rotation'])
    msg.points = [JointTrajectoryPoint(positions=[start - 0.01, 0.3], velocities=[0.0, 0.0],
                                       time_from_start=Duration(sec=1)),
                  JointTrajectoryPoint(positions=[start - 0.015, 0.3], velocities=[0.0, 0.0],
                                       time_from_start=Duration(sec=1, nanosec=500_000_000))]
    rig.trajectory_pub.publish(msg)
    assert rig.ros.spin_until(lambda: abs(rig.position() - (start - 0.015)) < 2e-5
                              and rig.still(0.1), 20.0), rig.position() - start
    offset = rig.surface_offset
    reference = {_stamp(m): m.position[INSERTION] for m in rig.reference if _stamp(m) > since}
    actual = {_stamp(m): m.tip_depth + offset for m in rig.truth if _stamp(m) > since}
    common = sorted(set(reference) & set(actual))
    assert len(common) > 200
    error = np.array([actual[t] - reference[t] for t in common])
    moving = np.abs(np.diff([reference[t] for t in common])) > 0
    assert moving.sum() > 100  # it really moved along the trajectory
    assert np.max(np.abs(error)) < 5e-4  # the 20 Hz servo through the tissue's drag
    assert rig.reference[-1].position[3] == pytest.approx(0.3)  # the rotation too
    assert rig.counted('clipped') == 0 and rig.wait_counted('trajectories', 1) == 1


def test_the_velocity_set_point_stops_after_the_timeout(rig: Rig) -> None:
    start = rig.position()
    msg = TwistStamped()
    msg.twist.linear.z = -0.005  # out, away from the tissue
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rig.velocity_pub.publish(msg)
        rig.ros.spin_for(0.02)
    # the last one's time on the robot's clock (ROS time: the robot stamps ROS time at start plus
    # its simulated time, never ahead of the wall clock)
    last_sent = rig.node.get_clock().now().nanoseconds * 1e-9
    assert rig.ros.spin_until(lambda: rig.position() < start - 0.001 and rig.still(0.1),
                              10.0), (rig.position() - start, rig.procs[3].output()[-1500:])
    # stopped by its command timeout (0.1 s) and a 5 ms deceleration, not by a new command
    moving = [_stamp(m) for m in rig.reference if abs(m.velocity[INSERTION]) > 0.0]
    assert moving[-1] - last_sent < 0.1 + 0.005 + 0.1, moving[-1] - last_sent
    assert rig.wait_counted('timeouts', 1) >= 1


def test_bad_commands_are_refused_and_counted(rig: Rig) -> None:
    start = rig.position()
    refused = rig.counted('refused')
    bad = JointTrajectory(joint_names=['needle_insertion'])
    bad.points = [JointTrajectoryPoint(positions=[math.nan], time_from_start=Duration(sec=1))]
    rig.trajectory_pub.publish(bad)
    backwards = JointTrajectory(joint_names=['needle_insertion'])
    backwards.points = [
        JointTrajectoryPoint(positions=[start + 0.01], time_from_start=Duration(sec=2)),
        JointTrajectoryPoint(positions=[start + 0.02], time_from_start=Duration(sec=1))]
    rig.trajectory_pub.publish(backwards)
    beyond = JointTrajectory(joint_names=['needle_insertion'])
    beyond.points = [JointTrajectoryPoint(positions=[1.0], time_from_start=Duration(sec=1))]
    rig.trajectory_pub.publish(beyond)
    sideways = TwistStamped()
    sideways.twist.linear.x = 0.01
    rig.velocity_pub.publish(sideways)
    assert rig.wait_counted('refused', refused + 4) == refused + 4
    rig.ros.spin_for(0.3)
    assert rig.still(0.3) and abs(rig.position() - start) < 1e-6  # nothing moved
    log = rig.procs[3].output()
    assert 'non-finite value in positions' in log
    assert 'later than the point before' in log
    assert 'outside the joint limits' in log
    assert 'only twist.linear.z' in log
    fast = TwistStamped()
    fast.twist.linear.z = -1.0  # beyond the 50 mm/s limit: clipped, counted, followed
    clipped = rig.counted('clipped')
    rig.velocity_pub.publish(fast)
    assert rig.wait_counted('clipped', clipped + 1) == clipped + 1


def test_the_run_is_recorded_and_process_bag_ignores_the_commands(rig: Rig) -> None:
    from rosbags.rosbag2 import Reader

    assert rig.procs[0].stop() == 0, rig.procs[0].output()[-2000:]
    with Reader(rig.bag) as reader:
        recorded = {c.topic: c.msgcount for c in reader.connections}
    for topic in ('/needle/joint_commands', '/needle/insertion_velocity',
                  '/needle/insertion/status', '/needle/sim/truth', '/needle/cutting_force'):
        assert recorded.get(topic, 0) > 0, recorded
    assert not [t for t in recorded if '/_action/' in t]  # hidden: not recorded unless asked
    out = rig.bag.parent / 'processed'
    with RosProcess('needle_force_estimator', 'process_bag', [
            str(rig.bag), str(out), '--params-file', _share_config('porcine_tissue.yaml'),
            '--quiet']) as proc:
        assert proc.wait(timeout=120) == 0, proc.output()[-2000:]
    with Reader(out) as reader:
        processed = {c.topic: c.msgcount for c in reader.connections}
    for topic in ('/needle/joint_commands', '/needle/insertion_velocity',
                  '/needle/insertion/status'):
        assert processed[topic] == recorded[topic]  # copied as they were
    assert processed['/needle/velocity'] == recorded['/needle/joint_states']
    # Rerun: commanded against actual insertion, the controller's events
    from rerun.chunk import RrdReader

    rrd = rig.bag.parent / 'run.rrd'
    with RosProcess('needle_force_estimator', 'rerun_view',
                    ['--bag', str(rig.bag), '--save', str(rrd)]) as proc:
        assert proc.wait(timeout=120) == 0, proc.output()[-2000:]
    rows: dict[str, int] = {}
    for chunk in RrdReader(rrd).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows.get('/position/commanded') == recorded['/needle/joint_commands']
    assert rows.get('/velocity/commanded') == recorded['/needle/insertion/status']
    assert rows.get('/events/controller', 0) >= 6  # two goals: start, stop, end each

