"""Alignment of the 1 kHz velocity/friction estimates to the 200 Hz wrench stamps.

:class:`EstimateBuffer` is a fixed-capacity ring of velocity/friction estimates keyed by stamp
(preallocated numpy storage, nothing allocated per pushed sample). A node may push a
``VelocityEstimate`` (:meth:`EstimateBuffer.push_velocity`) and the ``FrictionEstimate`` of the
same stamp (:meth:`EstimateBuffer.push_friction`) separately, in either order, or both at once
(:meth:`EstimateBuffer.push`); a row is used only once both halves are in.
:meth:`EstimateBuffer.interpolate` returns the estimate at a wrench stamp with a status
(:class:`EstimateStatus`): interpolated, wait (retry later), held, stale, missing.

Offline, :func:`pushed_estimates` emulates the live wait (every estimate up to
``t + max_wait`` pushed before the wrench sample at ``t``) through the buffer itself, and
:func:`interpolated_estimates` computes the same for all samples at once with numpy;
``cutting_batch.run`` uses them. This module holds the
alignment; :mod:`cutting` the physics (tare, interaction and cutting force, phases, punctures).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray
from needle_common.params import check_int, check_range

if TYPE_CHECKING:
    from .cutting_config import CuttingConfig

__all__ = ['ACCELERATION', 'CONTACT_LENGTH', 'FRICTION', 'N_VALUES', 'POSITION', 'VELOCITY_FAST',
           'VELOCITY_SLOW', 'Estimate', 'EstimateBuffer', 'EstimateColumns', 'EstimateStatus',
           'interpolated_estimates', 'pushed_estimates']


# Columns of the buffer's value matrix.
POSITION, VELOCITY_FAST, VELOCITY_SLOW, ACCELERATION, FRICTION, CONTACT_LENGTH = range(6)
N_VALUES = 6


class EstimateStatus(IntEnum):
    """How :meth:`EstimateBuffer.interpolate` obtained the estimate at a wrench stamp.

    Attributes:
        OK: Bracketed by two estimates (or one at the stamp) and interpolated linearly; the
            nearer of the two is within ``max_estimate_age`` of the stamp.
        WAIT: No estimate at or after the stamp yet and the wait deadline (stamp + ``max_wait``)
            has not passed: hold the wrench sample and call again later.
        HELD: Only estimates on one side of the stamp (the newest is older than the stamp and the
            wait is over, or the wrench is older than the whole buffer); the nearest one is held
            (zero-order hold) and is within ``max_estimate_age``.
        STALE: As HELD or OK, but the nearest estimate is further than ``max_estimate_age`` from
            the stamp. The values are still returned; the output is flagged ``estimate_stale``.
        MISSING: The buffer holds no complete estimate; all values are NaN.

    """

    OK = 0
    WAIT = 1
    HELD = 2
    STALE = 3
    MISSING = 4


class Estimate(NamedTuple):
    """Velocity and friction estimate at a wrench stamp (SI, insertion axis).

    Attributes:
        position: Insertion position [m].
        velocity_fast: Needle velocity v_f [m/s] (fast observer).
        velocity_slow: Needle-tissue relative velocity v_s [m/s] (slow observer).
        acceleration: Needle acceleration a [m/s^2].
        friction_force: Friction force F_f [N].
        contact_length: Shaft length in contact L [m].
        age: Wrench stamp minus the stamp of the newest estimate used [s]; <= 0 when interpolated
            (the later estimate is at or after the stamp), > 0 when an older one is held.
        status: How the values were obtained.

    """

    position: float
    velocity_fast: float
    velocity_slow: float
    acceleration: float
    friction_force: float
    contact_length: float
    age: float
    status: EstimateStatus

    @property
    def stale(self) -> bool:
        """True when the values are not within ``max_estimate_age`` (STALE or MISSING)."""
        return self.status in (EstimateStatus.STALE, EstimateStatus.MISSING)


def _make_estimate(values: FloatArray, age: float, status: EstimateStatus) -> Estimate:
    """Build an :class:`Estimate` from a row of the buffer's value matrix."""
    return Estimate(
        position=float(values[POSITION]),
        velocity_fast=float(values[VELOCITY_FAST]),
        velocity_slow=float(values[VELOCITY_SLOW]),
        acceleration=float(values[ACCELERATION]),
        friction_force=float(values[FRICTION]),
        contact_length=float(values[CONTACT_LENGTH]),
        age=age,
        status=status,
    )


class EstimateBuffer:
    """Fixed-capacity ring buffer of velocity/friction estimates, ordered by stamp.

    Push API (every push returns True if stored, False if refused -- a non-finite value, or a
    stamp older than every row when the buffer is full -- so the caller can count drops):

    * :meth:`push_velocity` with a ``VelocityEstimate``'s stamp and fields,
    * :meth:`push_friction` with a ``FrictionEstimate``'s stamp, ``force`` and
      ``contact_length`` (the friction estimator stamps it with the velocity sample's stamp),
    * :meth:`push` with both halves at once (in-process pipeline, offline tools).

    The halves of one stamp may come in either order; a push with a stamp not yet in the buffer
    inserts a row in stamp order (normally at the end), evicting the oldest row when full. Only
    rows with both halves are used by :meth:`interpolate`. Storage is preallocated; a push
    allocates nothing.
    """

    def __init__(
        self,
        capacity: int = 1000,
        *,
        max_wait: float = 0.02,
        max_estimate_age: float = 0.05,
        stamp_tolerance: float = 1e-6,
        extra: int = 0,
    ) -> None:
        """Create an empty buffer.

        Args:
            capacity: Number of rows kept (oldest evicted first). >= 2.
            max_wait: Wait deadline [s] after a wrench stamp (see :class:`EstimateStatus`).
            max_estimate_age: Largest distance [s] between the wrench stamp and the nearest
                estimate before the estimate is stale.
            stamp_tolerance: Stamps closer than this [s] are the same stamp.
            extra: Further values per row, given to :meth:`push` and interpolated with the
                rest (:meth:`interpolate_extra`): the tissue choice's candidate frictions.

        Raises:
            ConfigError: If a value is out of range.

        """
        self._capacity = check_int('buffer_capacity', capacity, at_least=2)
        self._max_wait = check_range('max_wait', max_wait, at_least=0.0)
        self._max_age = check_range('max_estimate_age', max_estimate_age, greater_than=0.0)
        self._tolerance = check_range('stamp_tolerance', stamp_tolerance, at_least=0.0)
        self._stamps = np.full(self._capacity, np.nan)
        self._values = np.full((self._capacity, N_VALUES + extra), np.nan)
        self._no_values = np.full(N_VALUES + extra, np.nan)
        self._has_velocity = np.zeros(self._capacity, dtype=np.bool_)
        self._has_friction = np.zeros(self._capacity, dtype=np.bool_)
        self._head = 0  # physical index of the next row to write
        self._count = 0

    @classmethod
    def from_config(cls, config: CuttingConfig, extra: int = 0) -> EstimateBuffer:
        """Create a buffer with the capacity, wait and age limits of a config."""
        return cls(
            config.buffer_capacity,
            max_wait=config.max_wait,
            max_estimate_age=config.max_estimate_age,
            stamp_tolerance=config.stamp_tolerance,
            extra=extra,
        )

    def __len__(self) -> int:
        """Return the number of rows held (complete or not)."""
        return self._count

    @property
    def capacity(self) -> int:
        """Number of rows the buffer holds at most."""
        return self._capacity

    def clear(self) -> None:
        """Drop every row (e.g. after a clock jump)."""
        self._head = 0
        self._count = 0

    def _physical(self, logical: int) -> int:
        """Map a logical row (0 = oldest) to its storage index."""
        return (self._head - self._count + logical) % self._capacity

    def _row_for(self, stamp: float) -> int:
        """Return the storage index of the row with this stamp, inserting one if needed (-1: no).

        Scans back from the newest row (pushes are normally at or near the end).
        """
        if not math.isfinite(stamp):
            return -1
        position = 0  # logical index the new row would take
        for back in range(self._count):
            logical = self._count - 1 - back
            index = self._physical(logical)
            row_stamp = float(self._stamps[index])
            if abs(row_stamp - stamp) <= self._tolerance:
                return index
            if row_stamp < stamp:
                position = logical + 1
                break
        if self._count == self._capacity:
            if position == 0:
                return -1  # older than everything kept
            self._count -= 1  # evict the oldest; its slot is now self._head
            position -= 1
        # Shift rows [position, count) one slot towards the head.
        for logical in range(self._count - 1, position - 1, -1):
            source = self._physical(logical)
            target = self._physical(logical + 1)
            self._stamps[target] = self._stamps[source]
            self._values[target] = self._values[source]
            self._has_velocity[target] = self._has_velocity[source]
            self._has_friction[target] = self._has_friction[source]
        index = self._physical(position)
        self._count += 1
        self._head = (self._head + 1) % self._capacity
        self._stamps[index] = stamp
        self._values[index] = np.nan
        self._has_velocity[index] = False
        self._has_friction[index] = False
        return index

    def push_velocity(
        self,
        stamp: float,
        position: float,
        velocity_fast: float,
        velocity_slow: float,
        acceleration: float,
    ) -> bool:
        """Store the velocity half of the estimate at ``stamp``.

        Args:
            stamp: Stamp [s] of the joint sample (``VelocityEstimate.header.stamp``).
            position: Insertion position [m].
            velocity_fast: v_f [m/s].
            velocity_slow: v_s [m/s].
            acceleration: a [m/s^2].

        Returns:
            True if stored, False if refused (non-finite value or too old).

        """
        if not all(map(math.isfinite, (position, velocity_fast, velocity_slow, acceleration))):
            return False
        index = self._row_for(stamp)
        if index < 0:
            return False
        row = self._values[index]
        row[POSITION] = position
        row[VELOCITY_FAST] = velocity_fast
        row[VELOCITY_SLOW] = velocity_slow
        row[ACCELERATION] = acceleration
        self._has_velocity[index] = True
        return True

    def push_friction(self, stamp: float, friction_force: float, contact_length: float) -> bool:
        """Store the friction half of the estimate at ``stamp``.

        Args:
            stamp: Stamp [s] of the friction estimate (= its velocity sample's stamp).
            friction_force: F_f [N] (``FrictionEstimate.force``).
            contact_length: L [m].

        Returns:
            True if stored, False if refused (non-finite value or too old).

        """
        return self._friction_row(stamp, friction_force, contact_length) >= 0

    def _friction_row(self, stamp: float, friction_force: float, contact_length: float) -> int:
        """:meth:`push_friction`; returns the row's storage index (-1: refused)."""
        if not (math.isfinite(friction_force) and math.isfinite(contact_length)):
            return -1
        index = self._row_for(stamp)
        if index < 0:
            return -1
        self._values[index, FRICTION] = friction_force
        self._values[index, CONTACT_LENGTH] = contact_length
        self._has_friction[index] = True
        return index

    def push(
        self,
        stamp: float,
        position: float,
        velocity_fast: float,
        velocity_slow: float,
        acceleration: float,
        friction_force: float,
        contact_length: float,
        extra: npt.ArrayLike | None = None,
    ) -> bool:
        """Store a complete estimate (both halves) at ``stamp``.

        ``extra``: the further values (as many as the buffer has).

        Returns:
            True if stored, False if refused (non-finite value or too old).

        """
        values = (position, velocity_fast, velocity_slow, acceleration)
        if not all(map(math.isfinite, values)):
            return False
        index = self._friction_row(stamp, friction_force, contact_length)
        if index < 0:
            return False
        if extra is not None:
            self._values[index, N_VALUES:] = extra
        return self.push_velocity(stamp, *values)

    def _complete(self, index: int) -> bool:
        return bool(self._has_velocity[index] and self._has_friction[index])

    @property
    def newest_stamp(self) -> float | None:
        """Stamp [s] of the newest complete estimate, or None."""
        for back in range(self._count):
            index = self._physical(self._count - 1 - back)
            if self._complete(index):
                return float(self._stamps[index])
        return None

    def interpolate(self, stamp: float, *, now: float | None = None) -> Estimate:
        """Return the estimate at a wrench stamp (:meth:`_interpolated`)."""
        return _make_estimate(*self._interpolated(stamp, now))

    def interpolate_extra(self, stamp: float, *, now: float | None = None
                          ) -> tuple[Estimate, FloatArray]:
        """The estimate at a wrench stamp and the further values there (NaN: none)."""
        values, age, status = self._interpolated(stamp, now)
        return _make_estimate(values, age, status), values[N_VALUES:].copy()

    def _interpolated(self, stamp: float, now: float | None
                      ) -> tuple[FloatArray, float, EstimateStatus]:
        """Return the estimate's values at a wrench stamp, its age and status.

        Args:
            stamp: Wrench stamp [s].
            now: Current time [s] on the stamps' clock (the node's clock; sim time under
                ``/clock``). While ``now < stamp + max_wait`` and no estimate at or after the
                stamp is in, the status is WAIT. None: decide now, never WAIT (offline).

        Returns:
            The row of values, the age and the status (see :class:`EstimateStatus`).

        """
        later = -1  # complete row closest after the stamp
        earlier = -1  # complete row at or before the stamp
        for back in range(self._count):
            index = self._physical(self._count - 1 - back)
            if not self._complete(index):
                continue
            if float(self._stamps[index]) <= stamp + self._tolerance:
                earlier = index
                break
            later = index
        if earlier < 0 and later < 0:
            if now is not None and now < stamp + self._max_wait:
                return self._no_values, math.nan, EstimateStatus.WAIT
            return self._no_values, math.nan, EstimateStatus.MISSING
        if earlier >= 0:
            t_earlier = float(self._stamps[earlier])
            if abs(stamp - t_earlier) <= self._tolerance:
                return self._values[earlier], stamp - t_earlier, EstimateStatus.OK
            if later < 0:
                if now is not None and now < stamp + self._max_wait:
                    return self._values[earlier], stamp - t_earlier, EstimateStatus.WAIT
                age = stamp - t_earlier
                status = EstimateStatus.HELD if age <= self._max_age else EstimateStatus.STALE
                return self._values[earlier], age, status
            t_later = float(self._stamps[later])
            weight = (stamp - t_earlier) / (t_later - t_earlier)
            lo = self._values[earlier]
            hi = self._values[later]
            nearest = min(stamp - t_earlier, t_later - stamp)
            status = EstimateStatus.OK if nearest <= self._max_age else EstimateStatus.STALE
            return lo + weight * (hi - lo), stamp - t_later, status
        # The wrench is older than every complete estimate: hold the oldest one.
        age = stamp - float(self._stamps[later])
        status = EstimateStatus.HELD if -age <= self._max_age else EstimateStatus.STALE
        return self._values[later], age, status


class EstimateColumns(NamedTuple):
    """Estimates at many wrench stamps as columns (the offline batch form of :class:`Estimate`).

    Attributes:
        values: (n, 6) position, velocity_fast, velocity_slow, acceleration, friction_force,
            contact_length.
        age: (n,) [s].
        status: (n,) :class:`EstimateStatus` values.

    """

    values: FloatArray
    age: FloatArray
    status: npt.NDArray[np.int64]

    @classmethod
    def of(cls, estimates: list[Estimate]) -> EstimateColumns:
        """Columns of a list of estimates."""
        return cls(np.array([e[:N_VALUES] for e in estimates], dtype=np.float64).reshape(
            -1, N_VALUES), np.array([e.age for e in estimates], dtype=np.float64),
            np.array([int(e.status) for e in estimates], dtype=np.int64))

    def estimates(self) -> list[Estimate]:
        """The estimates, one per row."""
        members = list(EstimateStatus)
        return [Estimate(row[POSITION], row[VELOCITY_FAST], row[VELOCITY_SLOW],
                         row[ACCELERATION], row[FRICTION], row[CONTACT_LENGTH], a, members[st])
                for row, a, st in zip(self.values.tolist(), self.age.tolist(),
                                      self.status.tolist(), strict=True)]

    @property
    def stale(self) -> npt.NDArray[np.bool_]:
        """Per row: :attr:`Estimate.stale`."""
        return (self.status == EstimateStatus.STALE) | (self.status == EstimateStatus.MISSING)


def pushed_estimates(buffer: EstimateBuffer, max_wait: float, wrench_stamps: list[float],
            stamps: FloatArray, columns: list[FloatArray]) -> list[Estimate]:
    """Return the estimates at the wrench stamps through the live buffer.

    Before each wrench sample at ``t`` every estimate stamped up to ``t + max_wait`` is pushed
    (in stamp order), then :meth:`EstimateBuffer.interpolate` is called (never WAIT offline).
    """
    sorted_stamps = stamps.tolist()
    rows = list(zip(*(column.tolist() for column in columns), strict=True))
    push = buffer.push
    m = len(sorted_stamps)
    j = 0
    out = []
    for t in wrench_stamps:
        limit = t + max_wait
        while j < m and sorted_stamps[j] <= limit:
            push(sorted_stamps[j], *rows[j])
            j += 1
        out.append(buffer.interpolate(t))
    return out


def interpolated_estimates(buffer: EstimateBuffer, max_wait: float, t_wrench: FloatArray,
                  stamps: FloatArray, values: FloatArray) -> EstimateColumns | None:
    """What :func:`pushed_estimates` returns, computed for all wrench samples at once (numpy).

    Only for the common case where each push adds a complete row of its own: finite wrench
    stamps, finite estimates with stamps increasing by more than the stamp tolerance (no
    refused pushes, no merged rows). The buffer then holds the last ``capacity`` estimates
    pushed, and the rows :meth:`EstimateBuffer.interpolate` picks follow from two searches;
    the values come from the same float operations. Returns None outside that case.

    Args:
        buffer: An empty buffer (its limits are used; it is not changed).
        max_wait: The push horizon after a wrench stamp [s].
        t_wrench: Wrench stamps [s].
        stamps: Estimate stamps [s], sorted.
        values: Estimate rows in the buffer's column order, shape (M, 6).

    """
    tol, max_age, cap = buffer._tolerance, buffer._max_age, buffer._capacity
    n, m = t_wrench.shape[0], stamps.shape[0]
    if len(buffer) or not np.isfinite(t_wrench).all() or not np.isfinite(stamps).all() \
            or not np.isfinite(values).all() or (m > 1 and not (np.diff(stamps) > tol).all()):
        return None
    pushed = np.maximum.accumulate(np.searchsorted(stamps, t_wrench + max_wait, side='right')) \
        if n else np.zeros(0, dtype=np.int64)
    oldest = np.maximum(pushed - cap, 0)
    earlier = np.minimum(np.searchsorted(stamps, t_wrench + tol, side='right') - 1, pushed - 1)
    has_earlier = earlier >= oldest
    later = np.where(has_earlier, earlier + 1, oldest)
    has_later = later < pushed
    e_idx = np.where(has_earlier, earlier, 0)
    l_idx = np.where(has_later, later, 0)
    t_e = stamps[e_idx] if m else np.full(n, np.nan)
    t_l = stamps[l_idx] if m else np.full(n, np.nan)
    exact = has_earlier & (np.abs(t_wrench - t_e) <= tol)
    between = has_earlier & ~exact & has_later
    with np.errstate(invalid='ignore', divide='ignore'):
        weight = (t_wrench - t_e) / (t_l - t_e)
        nearest = np.minimum(t_wrench - t_e, t_l - t_wrench)
    age = np.full(n, np.nan)
    status = np.full(n, int(EstimateStatus.MISSING), dtype=np.int64)
    rows = np.full((n, N_VALUES), np.nan)
    # Held: the earlier one with nothing later, or the oldest when all are later.
    held_e = has_earlier & ~exact & ~has_later
    held_l = ~has_earlier & has_later
    age[exact | held_e] = (t_wrench - t_e)[exact | held_e]
    age[between | held_l] = (t_wrench - t_l)[between | held_l]
    status[exact] = EstimateStatus.OK
    status[held_e] = np.where(age[held_e] <= max_age, EstimateStatus.HELD, EstimateStatus.STALE)
    status[held_l] = np.where(-age[held_l] <= max_age, EstimateStatus.HELD,
                              EstimateStatus.STALE)
    status[between] = np.where(nearest[between] <= max_age, EstimateStatus.OK,
                               EstimateStatus.STALE)
    if m:
        pick_e = exact | held_e
        rows[pick_e] = values[e_idx[pick_e]]
        rows[held_l] = values[l_idx[held_l]]
        lo = values[e_idx[between]]
        hi = values[l_idx[between]]
        rows[between] = lo + weight[between, None] * (hi - lo)
    return EstimateColumns(rows, age, status)
