"""`offline.estimate` over a recording that arrives in pieces, in bounded memory.

The observer and friction models are the nodes' stateful cores (their ``process`` continues
from the state the previous piece left), so pieces give the same values as one whole run. The
zero-lag velocity comes from :class:`.zero_lag_stream.ZeroLagStream` (equal to the whole run's
to rounding); it gives a joint sample out once enough later ones are in, so a
:class:`JointPiece` covers the first ``count`` joint samples not yet covered. The
cutting stage is :func:`cutting.run` on each ready run of wrench samples with the estimates it
can reach: a wrench sample at ``t`` is ready once an estimate stamped after ``t + max_wait``
is in (the later ones cannot change it), and it reads at most the buffer's capacity of earlier
estimates, so a window of twice that many before it gives the values of the whole run.

That holds when estimate stamps increase and wrench stamps do not decrease (as in any
recording of a running robot). Otherwise :class:`NotStreamableError` is raised and the caller runs
`offline.estimate` over the whole recording instead; so it is for the ``'detected'`` contact
mode (the per-sample pipeline).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from . import cutting
from .cutting import CuttingEstimator, CuttingSeries, drop_saturated
from .friction import ContactTracker, FrictionModel, FrictionRun
from .observer import ObserverRun, VelocityObserver
from .offline import Configs
from .zero_lag_stream import ZeroLagStream


class NotStreamableError(Exception):
    """This recording (or contact mode) needs the whole-run estimate."""


class JointPiece(NamedTuple):
    """Velocity and friction estimates of the next ``count`` joint samples (in input order).

    Attributes:
        joint_valid: Per joint sample: True where a velocity estimate was produced.
        velocity: Observer outputs over the accepted samples.
        friction_valid: Per accepted sample: True where friction was produced.
        friction: Friction outputs over the accepted samples.
        count: Joint samples this piece covers.

    """

    joint_valid: npt.NDArray[np.bool_]
    velocity: ObserverRun
    friction_valid: npt.NDArray[np.bool_]
    friction: FrictionRun
    count: int


class WrenchPiece(NamedTuple):
    """Cutting estimates of the next ``count`` wrench samples (in the order they were added).

    Attributes:
        count: Wrench samples this piece covers.
        cutting: One row per wrench sample (``valid`` marks produced rows).
        entry_position: Per valid row: the detected entry [m] from the first puncture on,
            NaN before (as the live node reports it).

    """

    count: int
    cutting: CuttingSeries
    entry_position: npt.NDArray[np.float64]


class StreamingEstimator:
    """Observer -> friction -> cutting over pieces of a recording.

    Args:
        configs: The three stages' parameters (contact mode ``'fixed'`` or ``'tracked'``).
        zero_lag: The zero-lag velocity (:func:`observer.zero_lag`) instead of the live
            observers'.

    Raises:
        NotStreamableError: The ``'detected'`` contact mode.

    """

    def __init__(self, configs: Configs, *, zero_lag: bool = False) -> None:
        if configs.friction.contact_mode == 'detected':
            raise NotStreamableError('the detected contact mode runs sample by sample')
        self.configs = configs
        self._observer: VelocityObserver | ZeroLagStream = (
            ZeroLagStream(configs.observer) if zero_lag else VelocityObserver(configs.observer))
        self._joint_t = np.empty(0)  # stamps of the joint samples not yet covered
        self._friction = FrictionModel(configs.friction)
        self._tracker = ContactTracker(configs.friction)
        self.core = CuttingEstimator(configs.cutting)
        self._history = 2 * configs.cutting.buffer_capacity + 2
        self._est_t = np.empty(0)
        self._est_v = np.empty((0, 6))
        self._last_est = -np.inf
        self._wrench_t = np.empty(0)
        self._wrench_f = np.empty(0)
        self._last_wrench = -np.inf
        self._entry_on = False

    @property
    def pending(self) -> int:
        """Wrench samples added but not yet estimated."""
        return int(self._wrench_t.shape[0])

    def add_joints(self, stamps: npt.ArrayLike, positions: npt.ArrayLike) -> JointPiece:
        """Run the observer and friction over the next joint samples (stamps [s]).

        Returns:
            The estimates of the joint samples now final: these ones (causal), or the first
            ones not yet covered that have enough later samples (zero-lag).

        Raises:
            NotStreamableError: An accepted stamp does not increase.

        """
        t = np.asarray(stamps, dtype=np.float64)
        q = np.asarray(positions, dtype=np.float64)
        if isinstance(self._observer, VelocityObserver):
            return self._joints(t, self._observer.process(t, q))
        self._joint_t = np.concatenate([self._joint_t, t])
        return self._given(self._observer.process(t, q))

    def finish_joints(self) -> JointPiece | None:
        """The recording ended: the joint samples still waiting (zero-lag), or None."""
        if isinstance(self._observer, VelocityObserver) or not self._observer.waiting:
            return None
        return self._given(self._observer.finish())

    def _given(self, vel: ObserverRun) -> JointPiece:
        count = vel.valid.shape[0]
        t, self._joint_t = self._joint_t[:count], self._joint_t[count:]
        return self._joints(t, vel)

    def _joints(self, t: npt.NDArray[np.float64], vel: ObserverRun) -> JointPiece:
        ok = vel.valid
        vel_ok = ObserverRun(*(column[ok] for column in vel))  # type: ignore[arg-type]
        est_t = t[ok]
        v_rel = vel_ok.velocity_slow if self.configs.friction.velocity_source == 'slow' \
            else vel_ok.velocity_fast
        fr = self._friction.process(est_t, v_rel, self._tracker.contact_lengths(vel_ok.position))
        f_ok = fr.valid
        stamps_ok = est_t[f_ok]
        if stamps_ok.size:
            if not (stamps_ok[0] > self._last_est and (np.diff(stamps_ok) > 0).all()):
                raise NotStreamableError('joint stamps do not increase')
            self._last_est = float(stamps_ok[-1])
            rows = np.stack([vel_ok.position[f_ok], vel_ok.velocity_fast[f_ok],
                             vel_ok.velocity_slow[f_ok], vel_ok.acceleration[f_ok],
                             fr.force[f_ok], fr.contact_length[f_ok]], axis=1)
            self._est_t = np.concatenate([self._est_t, stamps_ok])
            self._est_v = np.concatenate([self._est_v, rows])
        return JointPiece(ok, vel_ok, f_ok, fr, t.shape[0])

    def add_wrenches(self, stamps: npt.ArrayLike, force_z: npt.ArrayLike) -> None:
        """Queue the next wrench samples (stamps [s], force.z [N]).

        Raises:
            NotStreamableError: A stamp is not finite or decreases.

        """
        t = np.asarray(stamps, dtype=np.float64)
        if not t.size:
            return
        if not (np.isfinite(t).all() and t[0] >= self._last_wrench and (np.diff(t) >= 0).all()):
            raise NotStreamableError('wrench stamps are not finite and non-decreasing')
        self._last_wrench = float(t[-1])
        self._wrench_t = np.concatenate([self._wrench_t, t])
        self._wrench_f = np.concatenate([self._wrench_f, drop_saturated(
            force_z, self.configs.cutting.force_range)])

    def cutting_ready(self, *, final: bool = False) -> WrenchPiece | None:
        """Estimate the queued wrench samples that no later joint sample can change.

        Args:
            final: The recording ended: estimate every queued sample.

        Returns:
            Their estimates, or None when none is ready.

        """
        max_wait = self.configs.cutting.max_wait
        t = self._wrench_t
        count = t.shape[0] if final else int(np.searchsorted(t + max_wait, self._last_est,
                                                              side='right'))
        if count == 0:
            return None
        stamps, values = self._est_t, self._est_v
        first = int(np.searchsorted(stamps, t[0] + max_wait, side='right'))
        s0 = max(0, first - self._history)
        cut = cutting.run(self.configs.cutting, t[:count], self._wrench_f[:count],
                          stamps[s0:], *(values[s0:, k] for k in range(5)),
                          contact_length=values[s0:, 5], estimator=self.core)
        last = int(np.searchsorted(stamps, t[count - 1] + max_wait, side='right'))
        keep = max(0, last - self._history)
        self._est_t, self._est_v = stamps[keep:], values[keep:]
        self._wrench_t, self._wrench_f = t[count:], self._wrench_f[count:]
        counts = cut.puncture_count[cut.valid]
        entry = np.full(counts.shape[0], np.nan)
        position = self.core.entry_detected_position
        if not self._entry_on:
            hit = np.flatnonzero(counts > 0)
            if hit.size:
                self._entry_on = True
                if position is not None:
                    entry[hit[0]:] = position
        elif position is not None:
            entry[:] = position
        return WrenchPiece(count, cut, entry)
