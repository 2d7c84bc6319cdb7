"""Commands into the simulated robot (``profile: commanded``): trajectories, set-points, limits.

The :class:`Commander` turns commands into the joint servos' reference, one row per physics step,
written ahead of the kernel, as a robot driver's controller does:

- **joint trajectories** (time-parameterised knots for all five joints or a subset, by name) are
  interpolated as ros2_control's joint_trajectory_controller does: linear between positions,
  cubic Hermite when the knots carry velocities, quintic when they carry accelerations too; from
  the commanded state at the trajectory's start to its first knot; the last knot is held. A new
  trajectory replaces the rest of the running one (all its joints) at its start time; a knot
  time is ``header.stamp + time_from_start`` (a zero stamp: on receipt).
- an **insertion velocity set-point** (with the needle's rotation rate) for teleoperation: the
  robot ramps to it at the acceleration limit; when no new set-point arrives within ``timeout``
  the set-point becomes zero, the robot decelerates and holds where it stopped (a lost master
  must not keep pushing). A set-point takes its joints over from a running trajectory.
- **limits**: every reference row keeps the joint limits (the servos' ``position_min`` /
  ``position_max``), the velocity limits and the acceleration limits. A command that cannot be
  followed within ``path_tolerance`` (a step, a speed beyond the limit, a joint limit in the
  way) is followed at the limits and *clipped*; a malformed command or a trajectory knot beyond
  a joint limit is *refused*. Both come back as an :class:`Outcome` with the reason, and are
  counted (:attr:`Commander.counts`); the node logs them and reports the counts on
  ``/diagnostics``.

Pure Python and numpy, no rclpy: the node converts messages, this module decides. Thread-safe
(one lock): commands arrive on the executor's thread while the simulation thread fills rows.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_robot_sim.kinematics import INSERTION, JOINT_NAMES, ROTATION

__all__ = ['CommandConfig', 'Commander', 'Outcome', 'TrajectoryPoint']

#: The joints an insertion velocity set-point drives: insertion and needle rotation.
VELOCITY_JOINTS = (INSERTION, ROTATION)
_HOLD, _TRAJECTORY, _VELOCITY = 0, 1, 2


@dataclass(frozen=True)
class CommandConfig:
    """Limits and timeout of the commanded mode (``profile: commanded``).

    Attributes:
        velocity_limit: largest joint speed per joint, JOINT_NAMES order [rad/s or m/s]
            (the needle's spin up to 20 pi rad/s: 600 rpm, 000's fastest).
        acceleration_limit: largest joint acceleration per joint [rad/s^2 or m/s^2].
        timeout: a velocity set-point older than this is replaced by zero: the robot
            decelerates and holds [s].
        path_tolerance: deviation from a commanded path beyond which the command counts as
            clipped [m or rad].

    """

    velocity_limit: tuple[float, ...] = (0.5, 0.5, 0.05, 20.0 * math.pi, 0.05)
    acceleration_limit: tuple[float, ...] = (2.0, 2.0, 1.0, 20.0, 1.0)
    timeout: float = 0.1
    path_tolerance: float = 1e-4


class TrajectoryPoint(NamedTuple):
    """One knot of a joint trajectory (the joints of the trajectory, in its order).

    Attributes:
        time_from_start: knot time after the trajectory's start [s].
        positions: joint positions [m or rad].
        velocities: joint velocities (empty: not given).
        accelerations: joint accelerations (empty: not given).

    """

    time_from_start: float
    positions: Sequence[float]
    velocities: Sequence[float] = ()
    accelerations: Sequence[float] = ()


class Outcome(NamedTuple):
    """What became of a command.

    Attributes:
        accepted: False when the command was refused (nothing changed).
        message: the reason of a refusal or a clip, '' when followed as given.

    """

    accepted: bool
    message: str = ''


class _Path:
    """A trajectory's knots in absolute time for some joints, with its degree (1, 3 or 5)."""

    def __init__(self, joints: list[int], times: np.ndarray, pos: np.ndarray,
                 vel: np.ndarray | None, acc: np.ndarray | None) -> None:
        self.joints = joints
        self.times = times
        self.pos = pos
        self.vel = vel
        self.acc = acc

    def anchored(self, t: float, pos: np.ndarray, vel: np.ndarray) -> _Path:
        """The path from the state (pos, vel) of its joints at time t on: knots after t."""
        keep = self.times > t
        zeros = np.zeros((1, len(self.joints)))
        times = np.concatenate([[t], self.times[keep]])
        p = np.vstack([pos[None, :], self.pos[keep]])
        v = None if self.vel is None else np.vstack([vel[None, :], self.vel[keep]])
        a = None if self.acc is None else np.vstack([zeros, self.acc[keep]])
        return _Path(self.joints, times, p, v, a)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the path's joints at time t (the last knot after it)."""
        times = self.times
        if t >= times[-1] or times.size == 1:
            return self.pos[-1], np.zeros(len(self.joints))
        i = max(0, int(np.searchsorted(times, t, side='right')) - 1)
        h = times[i + 1] - times[i]
        s = (t - times[i]) / h
        p0, p1 = self.pos[i], self.pos[i + 1]
        if self.vel is None:  # linear
            return p0 + s * (p1 - p0), (p1 - p0) / h
        v0, v1 = self.vel[i] * h, self.vel[i + 1] * h  # in units of the segment
        if self.acc is None:  # cubic Hermite
            c2 = 3 * (p1 - p0) - 2 * v0 - v1
            c3 = 2 * (p0 - p1) + v0 + v1
            return (p0 + s * (v0 + s * (c2 + s * c3)),
                    (v0 + s * (2 * c2 + 3 * s * c3)) / h)
        a0, a1 = self.acc[i] * h * h, self.acc[i + 1] * h * h  # quintic
        c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
        c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
        c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
        return (p0 + s * (v0 + s * (0.5 * a0 + s * (c3 + s * (c4 + s * c5)))),
                (v0 + s * (a0 + s * (3 * c3 + s * (4 * c4 + 5 * s * c5)))) / h)


class Commander:
    """The commanded mode's reference generator (see the module docstring).

    Args:
        config: limits and timeout.
        position_min, position_max: joint limits, JOINT_NAMES order [m or rad].
        dt: physics step [s].
        start: the pose held at start (5,) [m or rad].

    Attributes:
        counts: commands by outcome: ``trajectories``, ``velocity set-points`` (followed),
            ``refused``, ``clipped``, ``timeouts`` (set-points that lapsed).

    """

    def __init__(self, config: CommandConfig, position_min: npt.ArrayLike,
                 position_max: npt.ArrayLike, dt: float, start: npt.ArrayLike) -> None:
        """Hold ``start``; no command yet."""
        self.config = config
        self.dt = dt
        self._lo = np.asarray(position_min, dtype=float)
        self._hi = np.asarray(position_max, dtype=float)
        self._vmax = np.asarray(config.velocity_limit, dtype=float)
        self._amax = np.asarray(config.acceleration_limit, dtype=float)
        self._pos = np.clip(np.asarray(start, dtype=float), self._lo, self._hi)
        self._vel = np.zeros(5)
        self._hold = self._pos.copy()
        self._mode = [_HOLD] * 5
        self._path: _Path | None = None
        self._pending: list[tuple[float, _Path]] = []  # by start time
        self._setpoint = np.zeros(5)
        self._setpoint_time = -math.inf
        self._lapsed = True
        self._clip_noted = False  # the running command was already counted as clipped
        self._step = 0  # rows written up to this step
        self._lock = threading.Lock()
        self.clip_messages: list[str] = []  # clips seen while filling, for the node to log
        self.counts = {'trajectories': 0, 'velocity set-points': 0, 'refused': 0,
                       'clipped': 0, 'timeouts': 0}

    # -- commands
    def trajectory(self, joint_names: Sequence[str], points: Sequence[TrajectoryPoint],
                   start_time: float, now: float) -> Outcome:
        """Accept a joint trajectory starting at ``start_time`` [s, simulated], or refuse it.

        Args:
            joint_names: the joints the knots give, a subset of JOINT_NAMES.
            points: the knots, times strictly increasing.
            start_time: the trajectory's start [s] (the caller maps a zero stamp to ``now``).
            now: the current simulated time [s].

        """
        with self._lock:
            refusal = self._check_trajectory(joint_names, points, start_time, now)
            if refusal:
                self.counts['refused'] += 1
                return Outcome(False, refusal)
            joints = [JOINT_NAMES.index(n) for n in joint_names]
            times = start_time + np.array([p.time_from_start for p in points], dtype=float)
            pos = np.array([p.positions for p in points], dtype=float)
            vel = (np.array([p.velocities for p in points], dtype=float)
                   if all(len(p.velocities) for p in points) else None)
            acc = (np.array([p.accelerations for p in points], dtype=float)
                   if vel is not None and all(len(p.accelerations) for p in points) else None)
            # it replaces what runs from its start time on: trajectories due later are dropped
            self._pending = [(s, p) for s, p in self._pending if s < start_time]
            self._pending.append((start_time, _Path(joints, times, pos, vel, acc)))
            self.counts['trajectories'] += 1
            return Outcome(True)

    def _check_trajectory(self, names: Sequence[str], points: Sequence[TrajectoryPoint],
                          start: float, now: float) -> str:
        if not names:
            return 'refused: the trajectory names no joints'
        unknown = [n for n in names if n not in JOINT_NAMES]
        if unknown:
            return (f'refused: unknown joint(s) {unknown}; the joints are '
                    f'{", ".join(JOINT_NAMES)}')
        if len(set(names)) != len(names):
            return f'refused: joint names repeated in {list(names)}'
        if not points:
            return 'refused: the trajectory has no points'
        if not math.isfinite(start):
            return 'refused: the trajectory has no finite start time'
        previous = -math.inf
        for i, point in enumerate(points):
            t = point.time_from_start
            if not math.isfinite(t) or t < 0.0 or t <= previous:
                return (f'refused: point {i}: time_from_start {t:g} s must be finite, >= 0 and '
                        'later than the point before')
            previous = t
            if len(point.positions) != len(names):
                return (f'refused: point {i} has {len(point.positions)} positions for '
                        f'{len(names)} joints')
            for field, values in (('velocities', point.velocities),
                                  ('accelerations', point.accelerations)):
                if len(values) not in (0, len(names)):
                    return (f'refused: point {i} has {len(values)} {field} for {len(names)} '
                            'joints (give none or one per joint)')
            for field, values in (('positions', point.positions),
                                  ('velocities', point.velocities),
                                  ('accelerations', point.accelerations)):
                if not all(math.isfinite(v) for v in values):
                    return f'refused: point {i} has a non-finite value in {field}'
            for name, value in zip(names, point.positions, strict=True):
                j = JOINT_NAMES.index(name)
                if not self._lo[j] <= value <= self._hi[j]:
                    return (f'refused: point {i}: {name} = {value:g} is outside the joint '
                            f'limits [{self._lo[j]:g}, {self._hi[j]:g}]')
        if start + previous < now:
            return (f'refused: the trajectory ends at {start + previous:.3f} s, before now '
                    f'({now:.3f} s)')
        return ''

    def velocity(self, insertion: float, rotation: float, now: float) -> Outcome:
        """Accept an insertion velocity [m/s] and needle rotation rate [rad/s] set-point.

        Held for ``timeout`` after ``now`` [s, simulated]; beyond the velocity limits it is
        clipped to them (and counted); non-finite values are refused.
        """
        with self._lock:
            values = np.array([insertion, rotation], dtype=float)
            if not np.all(np.isfinite(values)):
                self.counts['refused'] += 1
                return Outcome(False, f'refused: non-finite velocity set-point ({insertion}, '
                               f'{rotation})')
            message = ''
            for j, value in zip(VELOCITY_JOINTS, values, strict=True):
                if abs(value) > self._vmax[j]:
                    message = (f'clipped: {JOINT_NAMES[j]} velocity {value:g} to the limit '
                               f'{self._vmax[j]:g}')
                self._setpoint[j] = float(np.clip(value, -self._vmax[j], self._vmax[j]))
                self._mode[j] = _VELOCITY
            self._setpoint_time = now
            self._lapsed = False
            self._clip_noted = bool(message)  # this set-point counts once, clipped or not
            self._drop_from_trajectories(VELOCITY_JOINTS)
            self.counts['clipped' if message else 'velocity set-points'] += 1
            return Outcome(True, message)

    def _drop_from_trajectories(self, joints: Sequence[int]) -> None:
        for j in joints:
            if self._path is not None and j in self._path.joints:
                self._path = self._restricted(self._path, j)
            pending = [(start, self._restricted(path, j) if j in path.joints else path)
                       for start, path in self._pending]
            self._pending = [(start, path) for start, path in pending if path is not None]

    @staticmethod
    def _restricted(path: _Path, joint: int) -> _Path | None:
        keep = [i for i, j in enumerate(path.joints) if j != joint]
        if not keep:
            return None
        sel = np.array(keep)
        return _Path([path.joints[i] for i in keep], path.times, path.pos[:, sel],
                     None if path.vel is None else path.vel[:, sel],
                     None if path.acc is None else path.acc[:, sel])

    # -- the reference
    def fill(self, cmd: np.ndarray, k: int, n: int) -> None:
        """Write the reference rows of steps k+1 .. k+n into the ring ``cmd`` (rows mod size).

        Row i holds the commanded positions (columns 0-4) and velocities (5-9) at time i * dt;
        row k must be the last one written (the kernel reads rows k .. k + n).
        """
        with self._lock:
            if k != self._step:
                raise ValueError(f'fill from step {k}: rows are written up to {self._step}')
            size = cmd.shape[0]
            for i in range(k + 1, k + n + 1):
                self._advance(i * self.dt)
                cmd[i % size, 0:5] = self._pos
                cmd[i % size, 5:10] = self._vel
            self._step = k + n

    def _advance(self, t: float) -> None:
        dt = self.dt
        while self._pending and t >= self._pending[0][0]:
            self._switch(t)
        if not self._lapsed and t - self._setpoint_time > self.config.timeout:
            self._lapsed = True
            self.counts['timeouts'] += 1
            for j in VELOCITY_JOINTS:
                self._setpoint[j] = 0.0
        targets: dict[int, tuple[float, float]] = {}
        if self._path is not None:
            p_d, v_d = self._path.sample(t)
            targets = {j: (float(p_d[c]), float(v_d[c])) for c, j in enumerate(self._path.joints)}
        deviation = False
        for j in range(5):
            p, v, a, vmax = self._pos[j], self._vel[j], self._amax[j], self._vmax[j]
            if self._mode[j] == _VELOCITY:  # ramp at the acceleration limit (not a clip)
                new = min(max(self._setpoint[j], v - a * dt), v + a * dt)
                limited = False
            else:
                p_d, v_d = targets.get(j, (self._hold[j], 0.0))
                want = (p_d - p) / dt
                brake = math.sqrt(2.0 * a * abs(p_d - p)) + abs(v_d)
                new = min(max(want, -vmax, -brake), vmax, brake)
                limited = abs(p + min(max(new, v - a * dt), v + a * dt) * dt - p_d) > (
                    self.config.path_tolerance)
            # the joint limits: brake so as to stop at them
            room_up = math.sqrt(2.0 * a * max(self._hi[j] - p, 0.0))
            room_down = math.sqrt(2.0 * a * max(p - self._lo[j], 0.0))
            if not -room_down <= new <= room_up:
                new = min(max(new, -room_down), room_up)
                limited = True
            new = min(max(new, v - a * dt), v + a * dt)  # the acceleration limit last
            self._vel[j] = new
            self._pos[j] = min(max(p + new * dt, self._lo[j]), self._hi[j])
            if self._mode[j] == _VELOCITY and self._lapsed and new == 0.0:
                self._mode[j] = _HOLD  # a lapsed set-point has stopped the joint: hold there
                self._hold[j] = self._pos[j]
            deviation = deviation or limited
        if deviation and not self._clip_noted:
            self._clip_noted = True
            self.counts['clipped'] += 1
            self.clip_messages.append(
                f'clipped at {t:.3f} s: the command needs more than the velocity, acceleration '
                'or joint limits allow; followed at the limits')

    def _switch(self, t: float) -> None:
        """The pending trajectory takes over at t (the old one's joints hold where they are)."""
        _, path = self._pending.pop(0)
        if self._path is not None:
            for j in self._path.joints:
                self._hold[j] = self._pos[j]
                self._mode[j] = _HOLD
        sel = path.joints
        self._path = path.anchored(t - self.dt, self._pos[sel].copy(), self._vel[sel].copy())
        for j in sel:
            self._mode[j] = _TRAJECTORY
        self._clip_noted = False

    def take_messages(self) -> list[str]:
        """The clip messages since the last call (the node logs them)."""
        with self._lock:
            out, self.clip_messages = self.clip_messages, []
            return out
