"""Closed-loop insertion: drive the needle at a speed until a stop condition holds.

The core of ``insertion_controller`` (no rclpy). One :class:`Insertion` per goal of the
``needle_msgs/action/Insert`` action: it reads the estimates the suite publishes (the velocity
estimate for the needle's position and speed, the cutting-force estimate for the tip force, the
tip depth, the phase and the punctures) and says what to command -- the goal's speed while it
runs, zero once it stopped -- and when it stopped, why, and when the needle came to rest.

Stop conditions (every one optional; the first that holds wins), on the estimates' own stamps so
a replayed run decides the same: the estimated tip depth reached ``depth``; ``N`` punctures
detected since the goal's start; the tip force above ``max_tip_force``; the needle's travel
beyond ``max_travel`` (the goal's, else the controller's); ``timeout``. Besides those the node
ends a goal on cancel, on a new goal (preempt), when the estimates stop (``estimate_timeout``)
and when the robot does not follow the command (:attr:`ControllerConfig.follow_time`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

from needle_common.params import ParameterConfig, param

__all__ = ['ControllerConfig', 'Goal', 'Insertion', 'Stop', 'StopReason', 'check_goal']


class StopReason(IntEnum):
    """Why an insertion stopped (the Insert action result's ``REASON_*`` constants)."""

    DEPTH = 1
    PUNCTURE = 2
    TIP_FORCE = 3
    TRAVEL = 4
    TIMEOUT = 5
    CANCELED = 6
    PREEMPTED = 7
    ESTIMATES_LOST = 8
    ROBOT_NOT_FOLLOWING = 9


#: Reasons that complete a goal as asked (the action's ``succeed``); the others abort it,
#: except CANCELED (``canceled``).
COMPLETED = frozenset({StopReason.DEPTH, StopReason.PUNCTURE, StopReason.TIP_FORCE,
                       StopReason.TRAVEL, StopReason.TIMEOUT})


@dataclass(frozen=True)
class ControllerConfig(ParameterConfig):
    """Parameters of ``insertion_controller``.

    Each field's unit, range and description are its schema entry (``schema()``).
    """

    max_speed: float = param(0.03, 'm/s', 'Fastest insertion a goal may ask for (a goal '
                             'asking more is rejected).', low=0.0, low_open=True, high=1.0)
    max_travel: float = param(0.12, 'm', 'Needle travel from a goal\'s start after which '
                              'every goal stops (a goal\'s own max_travel may be smaller).',
                              low=0.0, low_open=True, high=1.0)
    estimate_timeout: float = param(0.25, 's', 'A running goal stops (ESTIMATES_LOST) when no '
                                    'cutting-force estimate arrived for this long (steady '
                                    'clock); a goal is rejected without a recent one. Shorter '
                                    'stalls pause the needle: the commands go out with the '
                                    'estimates, and the robot holds after its own command '
                                    'timeout.', low=0.001, high=10.0)
    follow_time: float = param(0.5, 's', 'By this time after a goal\'s start the needle must '
                               'have moved a quarter of speed * follow_time, else the goal '
                               'stops (ROBOT_NOT_FOLLOWING).', low=0.01, high=60.0)
    rest_velocity: float = param(5e-4, 'm/s', 'The needle is at rest once its position (the '
                                 'velocity estimate\'s) stays within rest_velocity * rest_time '
                                 'for rest_time.', low=0.0, low_open=True, high=1.0)
    rest_time: float = param(0.02, 's', 'How long the needle stays within that band to be at '
                             'rest (the result reports the band\'s start).', low=0.001,
                             high=10.0)
    rest_timeout: float = param(2.0, 's', 'Longest wait for the needle at rest after a stop; '
                                'the result then reports no rest (NaN).', low=0.0, high=60.0)

    def __post_init__(self) -> None:
        """Validate (raises ConfigError, a ValueError naming parameter, value and range)."""
        self.validate_schema()


class Goal(NamedTuple):
    """An insertion goal (the Insert action's goal; 0 disables a condition).

    Attributes:
        speed: insertion speed [m/s], > 0.
        depth: stop at this estimated tip depth [m].
        max_travel: stop after this travel from the start [m] (0: the controller's).
        stop_after_punctures: stop after this many detected punctures.
        max_tip_force: stop when the estimated tip force exceeds this [N].
        timeout: stop after this long [s].

    """

    speed: float
    depth: float = 0.0
    max_travel: float = 0.0
    stop_after_punctures: int = 0
    max_tip_force: float = 0.0
    timeout: float = 0.0


def check_goal(goal: Goal, config: ControllerConfig) -> str:
    """Why ``goal`` must be rejected, or '' when it is acceptable."""
    values = (goal.speed, goal.depth, goal.max_travel, goal.max_tip_force, goal.timeout)
    if not all(math.isfinite(v) for v in values):
        return f'a goal value is not finite: {goal}'
    if not 0.0 < goal.speed <= config.max_speed:
        return (f'speed {goal.speed:g} m/s must be in (0, {config.max_speed:g}] (the '
                'controller\'s max_speed)')
    for name in ('depth', 'max_travel', 'max_tip_force', 'timeout'):
        if getattr(goal, name) < 0.0:
            return f'{name} {getattr(goal, name):g} must be >= 0 (0 = no such condition)'
    if goal.max_travel > config.max_travel:
        return (f'max_travel {goal.max_travel:g} m is beyond the controller\'s max_travel '
                f'{config.max_travel:g} m')
    return ''


class Stop(NamedTuple):
    """The decision to stop.

    Attributes:
        reason: the :class:`StopReason`.
        message: the reason in words, with the values that triggered it.
        stamp: stamp of the estimate that triggered it [s] (NaN when no estimate did).
        position: needle position then [m]; depth: estimated tip depth then [m].
        tip_force: estimated tip force then [N].
        punctures: punctures detected since the goal's start.

    """

    reason: StopReason
    message: str
    stamp: float
    position: float
    depth: float
    tip_force: float
    punctures: int


class Insertion:
    """One goal's state: what to command, when and why it stopped, when the needle rested.

    Args:
        goal: the goal (checked with :func:`check_goal`).
        config: the controller's parameters.
        position: the needle position at the start [m] (NaN: taken from the first sample).
        punctures: the estimator's puncture count at the start.

    """

    def __init__(self, goal: Goal, config: ControllerConfig, *, position: float,
                 punctures: int) -> None:
        """Start running (the command is the goal's speed)."""
        self.goal = goal
        self.config = config
        self.travel_limit = goal.max_travel or config.max_travel
        self.start_position = position
        self.start_punctures = punctures
        self.start_stamp = math.nan
        self.last_stamp = math.nan  # of the newest cutting-force estimate
        self.position = position
        self.velocity = 0.0
        self.depth = math.nan
        self.tip_force = math.nan
        self.phase = 0
        self.punctures = 0
        self.stop: Stop | None = None
        self.rest_stamp = math.nan  # when the needle came to rest after the stop
        self.rest_position = math.nan
        self.finished = False  # at rest, or the wait for it ran out
        self._still_since = math.nan  # since when the position stayed in the rest band
        self._still_position = math.nan
        self._followed = False

    @property
    def running(self) -> bool:
        """True until the decision to stop."""
        return self.stop is None

    @property
    def command(self) -> float:
        """The insertion velocity to command [m/s]: the goal's speed, zero once stopped."""
        return self.goal.speed if self.stop is None else 0.0

    @property
    def travel(self) -> float:
        """Needle travel since the start [m]."""
        return self.position - self.start_position

    def on_velocity(self, stamp: float, position: float, velocity: float) -> bool:
        """Take a velocity estimate; True when it finishes the goal (the needle at rest).

        ``velocity`` is reported in the feedback; rest is judged on ``position``.
        """
        if not (math.isfinite(position) and math.isfinite(velocity)):
            return False
        if math.isnan(self.start_position):
            self.start_position = position
        self.position, self.velocity = position, velocity
        if self.stop is None or self.finished:
            return False
        # at rest: the position stays within rest_velocity * rest_time for rest_time (the
        # encoder itself: an observer's velocity lags the stop by its time constant)
        band = self.config.rest_velocity * max(self.config.rest_time, 1e-3)
        if math.isnan(self._still_since) or abs(position - self._still_position) > band:
            self._still_since, self._still_position = stamp, position
        if stamp - self._still_since >= self.config.rest_time:
            self.rest_stamp, self.rest_position = self._still_since, self._still_position
            self.finished = True
        elif not math.isnan(self.stop.stamp) and stamp - self.stop.stamp > (
                self.config.rest_timeout):
            self.finished = True  # no rest within rest_timeout: rest stays NaN
        return self.finished

    def on_cutting(self, stamp: float, tip_depth: float, tip_force: float, phase: int,
                   puncture_count: int) -> Stop | None:
        """Take a cutting-force estimate; the :class:`Stop` when it triggers one (else None)."""
        if math.isnan(self.start_stamp):
            self.start_stamp = stamp
        self.last_stamp = stamp
        self.depth, self.tip_force, self.phase = tip_depth, tip_force, phase
        self.punctures = max(0, puncture_count - self.start_punctures)
        if self.stop is not None:
            return None
        goal = self.goal
        elapsed = stamp - self.start_stamp
        reason: tuple[StopReason, str] | None = None
        if goal.stop_after_punctures and self.punctures >= goal.stop_after_punctures:
            reason = (StopReason.PUNCTURE, f'puncture {self.punctures} detected at tip depth '
                      f'{tip_depth * 1e3:.2f} mm')
        elif goal.max_tip_force and tip_force > goal.max_tip_force:
            reason = (StopReason.TIP_FORCE, f'tip force {tip_force:.3f} N above the limit '
                      f'{goal.max_tip_force:g} N')
        elif goal.depth and math.isfinite(tip_depth) and tip_depth >= goal.depth:
            reason = (StopReason.DEPTH, f'tip depth {tip_depth * 1e3:.2f} mm reached the goal '
                      f'{goal.depth * 1e3:.2f} mm')
        elif self.travel >= self.travel_limit:
            reason = (StopReason.TRAVEL, f'needle travel {self.travel * 1e3:.2f} mm reached '
                      f'the limit {self.travel_limit * 1e3:.2f} mm')
        elif goal.timeout and elapsed >= goal.timeout:
            reason = (StopReason.TIMEOUT, f'{elapsed:.3f} s: the goal\'s timeout')
        elif not self._followed and elapsed >= self.config.follow_time:
            needed = 0.25 * goal.speed * self.config.follow_time
            if self.travel < needed:
                reason = (StopReason.ROBOT_NOT_FOLLOWING,
                          f'the needle moved {self.travel * 1e3:.2f} mm in {elapsed:.2f} s at '
                          f'a commanded {goal.speed * 1e3:.2f} mm/s (needed {needed * 1e3:.2f}'
                          ' mm): the robot does not follow insertion_velocity')
            self._followed = True
        if reason is None:
            return None
        return self.end(reason[0], reason[1], stamp)

    def end(self, reason: StopReason, message: str, stamp: float | None = None) -> Stop:
        """Stop now for ``reason`` (cancel, preempt, lost estimates; the conditions above).

        ``stamp``: of the estimate that triggered it (default: the newest cutting-force one).
        """
        if self.stop is None:
            self.stop = Stop(reason, message, self.last_stamp if stamp is None else stamp,
                             self.position, self.depth, self.tip_force, self.punctures)
            if reason == StopReason.PREEMPTED:
                self.finished = True  # the next goal commands the robot from here on
        return self.stop

    @property
    def time_to_rest(self) -> float:
        """From the decision to the needle at rest [s] (NaN: not at rest, or no stamp)."""
        if self.stop is None:
            return math.nan
        return self.rest_stamp - self.stop.stamp
