"""robot_sim as a real process: rates, joint names, quantization, wrench vs truth, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from needle_msgs.msg import InsertionTruth

import accounting
from ros_harness import RosContext, RosProcess, reliable_qos

JOINTS = ['rcm_yaw', 'rcm_pitch', 'needle_insertion', 'needle_rotation', 'stylet_insertion']
# 2000 counts/rev x4 decoding on a 2 mm lead screw (needle_robot_sim/robot.py, the issue)
INSERTION_RESOLUTION = 2e-3 / 8000
SHORT_RUN = ['-p', 'preset:=porcine_tissue', '-p', 'profile.depth:=0.03',
             '-p', 'profile.speed:=0.0254', '-p', 'profile.hold_time:=0.5',
             '-p', 'wait_for_subscribers:=1', '-p', 'start_delay:=0.5']


def run_sim(ros: RosContext, extra: list[str], timeout: float = 90.0) -> dict[str, list]:
    """Start robot_sim, collect joint states, wrench and truth until it exits by itself."""
    node = ros.node('sim_listener', namespace='needle')
    got: dict[str, list] = {'joint_states': [], 'wrench': [], 'sim/truth': []}
    types = {'joint_states': JointState, 'wrench': WrenchStamped, 'sim/truth': InsertionTruth}
    for topic, cls in types.items():
        node.create_subscription(cls, topic, got[topic].append, reliable_qos(20000))
    sim = RosProcess('needle_robot_sim', 'robot_sim', ros_args=[*SHORT_RUN, *extra])
    try:
        ros.spin_until(lambda: sim.returncode is not None, timeout)
        ros.spin_for(0.5)
        assert sim.returncode == 0, sim.output()
    finally:
        sim.stop()
    return got


def _values(msg) -> bytes:
    """A message's field values as bytes (floats bit for bit, strings, arrays), no padding."""
    out = []
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, 'get_fields_and_field_types'):
            out.append(_values(value))
        elif isinstance(value, float):
            out.append(np.float64(value).tobytes())
        elif isinstance(value, (list, tuple)) and value and isinstance(value[0], str):
            out.append('\0'.join(value).encode())
        elif hasattr(value, 'tobytes'):
            out.append(value.tobytes())
        else:
            out.append(repr(value).encode())
    return b'|'.join(out)


@pytest.fixture(scope='module')
def real_time_run() -> dict[str, list]:
    with RosContext() as ros:
        return run_sim(ros, ['-p', 'real_time_factor:=1.0'])


def test_rates_names_and_quantization(real_time_run: dict[str, list]) -> None:
    joints, wrenches = real_time_run['joint_states'], real_time_run['wrench']
    duration = 5.264  # the profile's length (simulator, short insert-hold-retract)
    assert len(joints) >= 0.98 * duration * 1000, f'{len(joints)} joint states'
    assert len(wrenches) >= 0.98 * duration * 200, f'{len(wrenches)} wrenches'
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in joints])
    assert np.median(np.diff(stamps)) == pytest.approx(1e-3, abs=1e-6)
    w_stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in wrenches])
    assert np.median(np.diff(w_stamps)) == pytest.approx(5e-3, abs=1e-6)
    assert all(list(m.name) == JOINTS for m in joints)
    assert all(len(m.velocity) == 0 and len(m.effort) == 0 for m in joints)
    insertion = np.array([m.position[2] for m in joints])
    counts = insertion / INSERTION_RESOLUTION
    assert np.max(np.abs(counts - np.round(counts))) < 1e-6
    assert insertion.max() > 0.025  # the needle went ~30 mm in
    assert all(m.header.frame_id == 'ft_sensor' for m in wrenches)


def test_force_z_agrees_with_truth(real_time_run: dict[str, list]) -> None:
    truth = {(m.header.stamp.sec, m.header.stamp.nanosec): m
             for m in real_time_run['sim/truth']}
    pairs = [(w.wrench.force.z, truth[(w.header.stamp.sec, w.header.stamp.nanosec)])
             for w in real_time_run['wrench']
             if (w.header.stamp.sec, w.header.stamp.nanosec) in truth]
    assert len(pairs) > 900
    residual = np.array([fz - (t.interaction_force + t.inertial_force) for fz, t in pairs])
    # sensor model: 1/512 N resolution, mN-level white noise, slow bias drift
    assert np.std(residual) < 0.01, np.std(residual)
    assert abs(np.mean(residual)) < 0.05
    peak = max(t.interaction_force for _, t in pairs)
    assert peak > 1.0  # the puncture (porcine: 1.284 N) and cutting really happened
    phases = {t.phase for _, t in pairs}
    assert {0, 1, 2, 4} <= phases


def test_same_seed_same_bytes() -> None:
    """Two real-time runs with one seed publish identical messages (compared by stamp).

    Compared field by field (floats bit for bit): Fast CDR leaves alignment padding
    uninitialised, so the serialized bytes of equal messages can differ in their padding.
    """
    runs = []
    for _ in range(2):
        with RosContext() as ros:
            got = run_sim(ros, ['-p', 'real_time_factor:=1.0', '-p', 'use_sim_time:=true',
                                '-p', 'seed:=7', '-p', 'profile.depth:=0.01'])
        runs.append({topic: {(m.header.stamp.sec, m.header.stamp.nanosec): _values(m)
                             for m in msgs} for topic, msgs in got.items()})
    for topic in runs[0]:
        common = runs[0][topic].keys() & runs[1][topic].keys()
        assert len(common) > 0.95 * len(runs[0][topic]), topic
        assert all(runs[0][topic][k] == runs[1][topic][k] for k in common), topic


def test_a_paused_robot_says_what_took_the_time_and_keeps_its_stamps_continuous() -> None:
    """A stopped process (SIGSTOP: the machine took its core) -> a warning with its timing."""
    import os
    import re
    import signal
    import time
    with RosContext() as ros:
        node = ros.node('pause_listener', namespace='needle')
        joints: list[JointState] = []
        node.create_subscription(JointState, 'joint_states', joints.append, reliable_qos(20000))
        node.create_subscription(WrenchStamped, 'wrench', lambda _m: None, reliable_qos(20000))
        sim = RosProcess('needle_robot_sim', 'robot_sim',
                         ros_args=[*SHORT_RUN, '-p', 'real_time_factor:=1.0'])
        try:
            assert ros.spin_until(lambda: len(joints) >= 500, 90.0), sim.output()
            os.killpg(sim.proc.pid, signal.SIGSTOP)
            time.sleep(0.3)  # the stimulus: a pause of known length, not a wait for a condition
            os.killpg(sim.proc.pid, signal.SIGCONT)
            ros.spin_until(lambda: sim.returncode is not None, 60.0)
            ros.spin_for(0.5)
            assert sim.returncode == 0, sim.output()
        finally:
            sim.stop()
    warnings = re.findall(r'(\d+) ms behind the real-time schedule at [0-9.]+ s; continuing '
                          r'from now \(\d+ times; the last \d+ physics steps took [0-9.]+ ms, '
                          r'publishing the previous sample [0-9.]+ ms\)', sim.output())
    assert warnings and max(int(ms) for ms in warnings) >= 250, sim.output()
    # it goes on from then: no burst to catch up, and no gap in the stamps a reader would count
    # as lost samples. The stamps stay on the 1 ms grid and span no more than the samples
    # published (best-effort transport may drop a sample under load; the pause adds no gap)
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                       for m in joints])
    steps = np.diff(stamps) / 1e6  # ms
    assert np.all(np.abs(steps - np.round(steps)) < 1e-3) and np.all(steps >= 1), steps
    published = accounting.sim_published(sim.output())[1]
    span_ms = (stamps[-1] - stamps[0]) / 1e6
    assert span_ms <= published - 1 + 1e-3, (span_ms, published)
