"""The insertion controller's core: goals checked, stop conditions, rest, reasons."""

from __future__ import annotations

import math

import pytest

from needle_force_estimator.control import insertion as control
from needle_msgs.action import Insert

ControllerConfig, Goal, Insertion = control.ControllerConfig, control.Goal, control.Insertion
StopReason, check_goal = control.StopReason, control.check_goal
CONFIG = ControllerConfig()


def drive(insertion: Insertion, *, seconds: float, speed: float, force: float = 0.1,
          punctures_at: float = math.inf, start: float = 0.0, depth0: float = -0.005) -> None:
    """Feed 200 Hz cutting and 1 kHz velocity samples of a needle moving at ``speed``."""
    position = 0.0
    for i in range(int(round(seconds * 1000))):
        t = start + i * 1e-3
        position += speed * 1e-3 if i else 0.0
        insertion.on_velocity(t, position, speed if insertion.running else 0.0)
        if i % 5 == 0:
            insertion.on_cutting(t, depth0 + position, force, 2,
                                 int(t - start >= punctures_at))
            if not insertion.running:
                speed = 0.0


def test_reasons_are_the_actions_constants() -> None:
    for reason in StopReason:
        assert getattr(Insert.Result, f'REASON_{reason.name}') == int(reason)


@pytest.mark.parametrize(('goal', 'text'), [
    (Goal(0.0), 'speed'), (Goal(0.05), 'max_speed'), (Goal(math.nan), 'not finite'),
    (Goal(0.01, depth=-1.0), 'depth'), (Goal(0.01, max_travel=0.5), 'max_travel'),
    (Goal(0.01, timeout=math.inf), 'not finite'),
])
def test_bad_goals_are_rejected_with_the_reason(goal: Goal, text: str) -> None:
    assert text in check_goal(goal, CONFIG)


def test_stop_after_the_first_puncture() -> None:
    insertion = Insertion(Goal(0.01, stop_after_punctures=1), CONFIG, position=math.nan,
                          punctures=0)
    assert insertion.command == 0.01
    drive(insertion, seconds=2.0, speed=0.01, punctures_at=1.0)
    assert insertion.stop is not None and insertion.stop.reason == StopReason.PUNCTURE
    assert insertion.stop.stamp == pytest.approx(1.0)
    assert insertion.stop.position == pytest.approx(0.01, abs=1e-4)
    assert insertion.command == 0.0
    assert insertion.finished  # at rest: the position still for rest_time
    assert insertion.time_to_rest == pytest.approx(0.0, abs=2e-3)  # it stopped at once
    assert insertion.rest_position == pytest.approx(insertion.stop.position, abs=1e-5)
    assert StopReason.PUNCTURE in control.COMPLETED


def test_punctures_count_from_the_goals_start() -> None:
    insertion = Insertion(Goal(0.01, stop_after_punctures=1), CONFIG, position=0.0,
                          punctures=3)  # three before this goal
    insertion.on_velocity(0.0, 0.0, 0.0)
    assert insertion.on_cutting(0.0, 0.01, 0.1, 2, 3) is None
    stop = insertion.on_cutting(0.005, 0.01, 0.1, 2, 4)
    assert stop is not None and stop.punctures == 1


@pytest.mark.parametrize(('goal', 'reason'), [
    (Goal(0.01, depth=0.004), StopReason.DEPTH),
    (Goal(0.01, max_tip_force=0.5), StopReason.TIP_FORCE),
    (Goal(0.01, max_travel=0.003), StopReason.TRAVEL),
    (Goal(0.01, timeout=0.25), StopReason.TIMEOUT),
])
def test_each_stop_condition(goal: Goal, reason: StopReason) -> None:
    insertion = Insertion(goal, CONFIG, position=math.nan, punctures=0)
    force = 0.6 if reason == StopReason.TIP_FORCE else 0.1
    drive(insertion, seconds=2.0, speed=0.01, force=force)
    assert insertion.stop is not None and insertion.stop.reason == reason, insertion.stop
    if reason == StopReason.DEPTH:
        assert insertion.stop.depth == pytest.approx(0.004, abs=1e-4)
    if reason == StopReason.TRAVEL:
        assert insertion.stop.position == pytest.approx(0.003, abs=1e-4)
    if reason == StopReason.TIMEOUT:
        assert insertion.stop.stamp == pytest.approx(0.25)


def test_the_controllers_travel_limit_holds_without_a_goal_limit() -> None:
    insertion = Insertion(Goal(0.02), ControllerConfig(max_travel=0.01), position=math.nan,
                          punctures=0)
    drive(insertion, seconds=1.0, speed=0.02)
    assert insertion.stop is not None and insertion.stop.reason == StopReason.TRAVEL


def test_a_robot_that_does_not_follow_stops_the_goal() -> None:
    insertion = Insertion(Goal(0.01, timeout=5.0), CONFIG, position=math.nan, punctures=0)
    drive(insertion, seconds=1.0, speed=0.0)
    assert insertion.stop is not None
    assert insertion.stop.reason == StopReason.ROBOT_NOT_FOLLOWING
    assert insertion.stop.stamp == pytest.approx(CONFIG.follow_time, abs=5e-3)
    assert 'does not follow' in insertion.stop.message


def test_end_keeps_the_first_reason_and_preempt_finishes_at_once() -> None:
    insertion = Insertion(Goal(0.01, timeout=5.0), CONFIG, position=0.0, punctures=0)
    insertion.on_cutting(0.1, 0.0, 0.0, 1, 0)
    first = insertion.end(StopReason.CANCELED, 'canceled')
    assert first.stamp == 0.1 and not insertion.finished
    assert insertion.end(StopReason.PREEMPTED, 'x') is first
    preempted = Insertion(Goal(0.01, timeout=5.0), CONFIG, position=0.0, punctures=0)
    preempted.end(StopReason.PREEMPTED, 'a new goal')
    assert preempted.finished and math.isnan(preempted.time_to_rest)


def test_no_rest_within_rest_timeout_reports_nan() -> None:
    insertion = Insertion(Goal(0.01, timeout=0.1), ControllerConfig(rest_timeout=0.5),
                          position=0.0, punctures=0)
    insertion.on_cutting(0.0, 0.0, 0.0, 1, 0)
    insertion.on_cutting(0.1, 0.0, 0.0, 1, 0)
    assert insertion.stop is not None
    for i in range(1000):  # still moving (a robot that does not stop)
        if insertion.on_velocity(0.1 + i * 1e-3, 0.001 * i, 0.01):
            break
    assert insertion.finished and math.isnan(insertion.rest_position)
    assert math.isnan(insertion.time_to_rest)
