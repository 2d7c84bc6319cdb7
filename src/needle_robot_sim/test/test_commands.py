"""The commanded mode: trajectory interpolation, velocity set-points, limits, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from needle_robot_sim.commands import CommandConfig, Commander, TrajectoryPoint
from needle_robot_sim.kinematics import INSERTION, JOINT_NAMES, ROTATION
from needle_robot_sim.simulator import Simulator, load_preset

DT = 1e-3
LO = (-0.6, -0.6, -0.05, -4 * math.pi, -0.05)
HI = (0.6, 0.6, 0.25, 4 * math.pi, 0.05)


def commander(**changes: object) -> Commander:
    return Commander(CommandConfig(**changes), LO, HI, DT, (0.0, 0.0, 0.0, 0.0, 0.0))


def run(c: Commander, seconds: float) -> np.ndarray:
    """Fill the reference for ``seconds``; rows (n, 10) at times DT, 2 DT, ..."""
    n = int(round(seconds / DT))
    ring = np.zeros((n + 1, 10))
    c.fill(ring, c._step, n)  # noqa: SLF001 - the test drives the commander from its last row
    return ring[1:]


def test_cubic_knots_are_followed_exactly_within_the_limits() -> None:
    # a cubic Hermite segment between two knots is the cubic through them: compare closed form
    c = commander()
    points = [TrajectoryPoint(1.0, [0.01], [0.0]), TrajectoryPoint(2.0, [0.02], [0.005])]
    assert c.trajectory(['needle_insertion'], points, 0.0, 0.0).accepted
    rows = run(c, 2.5)
    t = np.arange(1, rows.shape[0] + 1) * DT
    # first segment: from the start state (0, 0) at t = 0 to (0.01, 0) at 1 s
    s = t[t <= 1.0]
    expected = 0.01 * (3 * s**2 - 2 * s**3)
    assert np.max(np.abs(rows[: s.size, INSERTION] - expected)) < 1e-9
    # second: p0 0.01, v0 0, p1 0.02, v1 0.005 over 1 s
    u = t[(t > 1.0) & (t < 2.0 - 1e-9)] - 1.0  # (ending with a velocity then stops it)
    c2, c3 = 3 * 0.01 - 0.005, -2 * 0.01 + 0.005
    expected = 0.01 + c2 * u**2 + c3 * u**3
    assert np.max(np.abs(rows[s.size:s.size + u.size, INSERTION] - expected)) < 1e-9
    assert rows[-1, INSERTION] == pytest.approx(0.02, abs=1e-5)  # the last knot held
    assert rows[-1, 5 + INSERTION] == 0.0
    assert c.counts['clipped'] == 0 and c.counts['trajectories'] == 1


def test_linear_and_quintic_interpolation() -> None:
    c = commander(acceleration_limit=(1e3,) * 5, velocity_limit=(10.0,) * 5)
    # positions only: linear (the velocity step at the start is within the large limits)
    assert c.trajectory(['rcm_yaw'], [TrajectoryPoint(0.5, [0.1])], 0.0, 0.0).accepted
    rows = run(c, 0.5)
    assert rows[249, 0] == pytest.approx(0.05, abs=1e-6)
    assert rows[249, 5] == pytest.approx(0.2, abs=1e-6)
    # with accelerations: quintic, zero velocity and acceleration at both ends -> 10 s^3 - ...
    c = commander()
    point = TrajectoryPoint(1.0, [0.01], [0.0], [0.0])
    assert c.trajectory(['stylet_insertion'], [point], 0.0, 0.0).accepted
    rows = run(c, 1.0)
    s = np.arange(1, 1001) * DT
    expected = 0.01 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    assert np.max(np.abs(rows[:, 4] - expected)) < 1e-9


def test_a_new_trajectory_replaces_the_old_at_its_start_time() -> None:
    c = commander()
    slow = [TrajectoryPoint(4.0, [0.04], [0.0])]
    assert c.trajectory(['needle_insertion'], slow, 0.0, 0.0).accepted
    back = [TrajectoryPoint(1.0, [0.0], [0.0])]
    assert c.trajectory(['needle_insertion'], back, 2.0, 0.0).accepted  # starts at 2 s
    rows = run(c, 4.0)
    t = np.arange(1, rows.shape[0] + 1) * DT
    before = rows[t < 2.0 - 1e-9, INSERTION]
    s = t[t < 2.0 - 1e-9] / 4.0
    assert np.max(np.abs(before - 0.04 * (3 * s**2 - 2 * s**3))) < 1e-9  # the old one, to 2 s
    assert rows[-1, INSERTION] == pytest.approx(0.0, abs=1e-12)  # the new one from 2 s
    assert np.max(rows[:, INSERTION]) < 0.021  # the old one's 40 mm never reached


def test_velocity_set_point_ramps_then_stops_after_the_timeout() -> None:
    c = commander(timeout=0.1)
    assert c.velocity(0.02, 0.5, 0.0).accepted
    rows = run(c, 0.5)
    v = rows[:, 5 + INSERTION]
    # ramps at 1 m/s^2 to 20 mm/s (20 ms), holds to the timeout, ramps down (20 ms), stops
    assert v[9] == pytest.approx(0.01, rel=1e-6)
    assert np.max(v) == pytest.approx(0.02)
    stopped = np.flatnonzero(v == 0.0)
    first_stop = stopped[stopped > 10][0]
    assert (first_stop + 1) * DT == pytest.approx(0.1 + 0.02 + DT, abs=2 * DT)
    assert np.all(v[first_stop:] == 0.0)
    assert np.all(rows[first_stop:, INSERTION] == rows[first_stop, INSERTION])  # holds
    assert rows[-1, 5 + ROTATION] == 0.0
    assert c.counts['timeouts'] == 1 and c.counts['velocity set-points'] == 1


def test_limits_clip_and_count() -> None:
    c = commander()
    outcome = c.velocity(0.2, 0.0, 0.0)  # beyond the 50 mm/s limit
    assert outcome.accepted and 'clipped' in outcome.message
    assert c.counts['clipped'] == 1
    rows = run(c, 0.05)
    assert np.max(rows[:, 5 + INSERTION]) == pytest.approx(0.05)
    # towards the joint limit (0.25 m): it brakes and stops there, counted as clipped
    c = commander(timeout=60.0)
    c.velocity(0.05, 0.0, 0.0)
    rows = run(c, 6.0)
    assert np.max(rows[:, INSERTION]) <= HI[INSERTION]
    assert rows[-1, INSERTION] == pytest.approx(HI[INSERTION], abs=1e-6)
    assert rows[-1, 5 + INSERTION] == pytest.approx(0.0, abs=2e-3)
    assert c.counts['clipped'] == 1
    assert c.take_messages() and not c.take_messages()
    # an infeasible step of a trajectory: followed at the limits, counted once
    c = commander()
    assert c.trajectory(['needle_insertion'], [TrajectoryPoint(0.01, [0.02])], 0.0, 0.0).accepted
    rows = run(c, 1.0)
    assert np.max(np.abs(rows[:, 5 + INSERTION])) <= 0.05 + 1e-12
    assert np.max(np.abs(np.diff(rows[:, 5 + INSERTION]))) <= 1.0 * DT + 1e-12
    assert rows[-1, INSERTION] == pytest.approx(0.02, abs=1e-6)
    assert c.counts['clipped'] == 1


@pytest.mark.parametrize(('names', 'points', 'start', 'reason'), [
    (['needle_insertion'], [TrajectoryPoint(1.0, [math.nan])], 0.0, 'non-finite'),
    (['needle_insertion'], [TrajectoryPoint(1.0, [0.3])], 0.0, 'outside the joint limits'),
    (['needle_insertion'], [TrajectoryPoint(1.0, [0.01]), TrajectoryPoint(0.5, [0.02])], 0.0,
     'later than the point before'),
    (['needle_insertion'], [TrajectoryPoint(1.0, [0.01, 0.0])], 0.0, '2 positions for 1'),
    (['needle_insertion'], [TrajectoryPoint(1.0, [0.01], [0.0, 0.0])], 0.0, 'velocities'),
    (['tip'], [TrajectoryPoint(1.0, [0.01])], 0.0, 'unknown joint'),
    (['rcm_yaw', 'rcm_yaw'], [TrajectoryPoint(1.0, [0.0, 0.0])], 0.0, 'repeated'),
    (['rcm_yaw'], [], 0.0, 'no points'),
    (['rcm_yaw'], [TrajectoryPoint(1.0, [0.0])], -5.0, 'before now'),
])
def test_bad_trajectories_are_refused(names: list[str], points: list[TrajectoryPoint],
                                      start: float, reason: str) -> None:
    c = commander()
    run(c, 0.1)
    outcome = c.trajectory(names, points, start, 0.1)
    assert not outcome.accepted and reason in outcome.message
    assert c.counts['refused'] == 1
    rows = run(c, 0.2)
    assert np.all(rows == 0.0)  # nothing moved


def test_bad_velocity_set_points_are_refused() -> None:
    c = commander()
    assert not c.velocity(math.inf, 0.0, 0.0).accepted
    assert not c.velocity(0.01, math.nan, 0.0).accepted
    assert c.counts['refused'] == 2
    assert np.all(run(c, 0.1) == 0.0)


def test_the_simulated_robot_follows_a_trajectory_within_the_servo_error() -> None:
    params = {**load_preset('porcine_tissue'), 'profile': 'commanded', 'seed': 3}
    sim = Simulator(params)
    assert sim.commander is not None and math.isinf(sim.duration)
    start = float(sim.joint_positions[INSERTION])
    points = [TrajectoryPoint(2.0, [start + 0.03, 0.5], [0.0, 0.0]),
              TrajectoryPoint(3.0, [start + 0.03, 0.5], [0.0, 0.0])]
    outcome = sim.commander.trajectory(['needle_insertion', 'needle_rotation'], points,
                                       sim.time, sim.time)
    assert outcome.accepted
    rec = sim.run(3500, record=True)
    assert rec is not None
    error = rec.joint_positions[:, INSERTION] - rec.commands[:, INSERTION]
    # 20 Hz servo with feedforward, cutting into tissue at up to 22 mm/s: sub-millimetre
    assert np.max(np.abs(error)) < 5e-4
    assert rec.joint_positions[-1, INSERTION] == pytest.approx(start + 0.03, abs=2e-5)
    assert rec.joint_positions[-1, ROTATION] == pytest.approx(0.5, abs=1e-3)
    assert rec.truth['tip_depth'][-1] > 0.02  # it went into the tissue
    assert rec.truth['commanded_depth'][-1] == pytest.approx(
        start + 0.03 - sim.config.tissue.surface_offset)
    assert sim.commander.counts == {'trajectories': 1, 'velocity set-points': 0,
                                    'refused': 0, 'clipped': 0, 'timeouts': 0}
    assert len(JOINT_NAMES) == rec.commands.shape[1] // 2
