"""`offline.estimate` over a recording that arrives in pieces, in bounded memory.

The observer and friction models are the nodes' stateful cores (their ``process`` continues
from the state the previous piece left), so pieces give the same values as one whole run. The
zero-lag velocity comes from :class:`.zero_lag_stream.ZeroLagStream` (equal to the whole run's
to rounding); it gives a joint sample out once enough later ones are in, so a
:class:`JointPiece` covers the first ``count`` joint samples not yet covered. The
cutting stage is ``core.cutting_batch.run`` on each ready run of wrench samples with the
estimates it can reach: a wrench sample at ``t`` is ready once an estimate stamped after
``t + max_wait`` is in (the later ones cannot change it), and it reads at most the buffer's
capacity of earlier estimates, so a window of twice that many before it gives the values of the
whole run.

That holds when estimate stamps increase and wrench stamps do not decrease (as in any
recording of a running robot). Otherwise :class:`NotStreamableError` is raised and the caller runs
`offline.estimate` over the whole recording instead. The ``'detected'`` contact mode (friction
that depends on the puncture the cutting stage detects from it) streams too: see
:class:`StreamingEstimator`.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ..core import cutting_batch
from ..core.cutting import CuttingEstimator
from ..core.cutting_batch import CuttingSeries
from ..core.cutting_config import drop_saturated
from ..core.friction import ContactTracker, FrictionModel
from ..core.friction_config import FrictionRun
from ..core.observer import VelocityObserver
from ..core.observer_config import ObserverRun
from ..core.tissue_bank import TissueBank
from .whole_bag import Configs, puncture_stamp
from .zero_lag_stream import ZeroLagStream


class NotStreamableError(Exception):
    """This recording, contact mode or bag needs the whole-recording path (reason: the text)."""


class JointPiece(NamedTuple):
    """Velocity and friction estimates of the next ``count`` joint samples (in input order).

    Attributes:
        joint_valid: Per joint sample: True where a velocity estimate was produced.
        velocity: Observer outputs over the accepted samples.
        friction_valid: Per accepted sample: True where friction was produced.
        friction: Friction outputs over the accepted samples.
        count: Joint samples this piece covers.
        rotation: Per accepted sample: the rotation joint's position [rad] the friction took
            (NaN: none; a held piece's friction is run again from it).

    """

    joint_valid: npt.NDArray[np.bool_]
    velocity: ObserverRun
    friction_valid: npt.NDArray[np.bool_]
    friction: FrictionRun
    count: int
    rotation: npt.NDArray[np.float64]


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


def check_wrench_stamps(stamps: npt.NDArray[np.float64], last: float) -> float:
    """The last of a non-empty piece of wrench stamps that follows the stamp ``last``.

    Raises:
        NotStreamableError: A stamp is not finite or decreases (the whole path takes it).

    """
    if not (np.isfinite(stamps).all() and stamps[0] >= last and (np.diff(stamps) >= 0).all()):
        raise NotStreamableError('wrench stamps are not finite and non-decreasing')
    return float(stamps[-1])


def empty_piece() -> JointPiece:
    """A piece of no joint samples."""
    nothing, no = np.empty(0), np.empty(0, dtype=bool)
    return JointPiece(no, ObserverRun(nothing, nothing, nothing, nothing, no, no), no,
                      FrictionRun(nothing, nothing, nothing, nothing, nothing, no, no, nothing,
                                  nothing, nothing), 0, nothing)


def cat_pieces(pieces: list[JointPiece]) -> JointPiece:
    """One piece from consecutive ones."""
    first = pieces[0]
    if len(pieces) == 1:
        return first
    return JointPiece(np.concatenate([p.joint_valid for p in pieces]),
                      ObserverRun(*(np.concatenate(c) for c in zip(
                          *(p.velocity for p in pieces), strict=True))),
                      np.concatenate([p.friction_valid for p in pieces]),
                      FrictionRun(*(np.concatenate(c) for c in zip(
                          *(p.friction for p in pieces), strict=True))),
                      sum(p.count for p in pieces),
                      np.concatenate([p.rotation for p in pieces]))


def split_piece(piece: JointPiece, count: int) -> tuple[JointPiece, JointPiece]:
    """The first ``count`` joint samples of a piece, and the rest."""
    m = int(piece.joint_valid[:count].sum())

    def part(rows: slice, valid: slice, n: int) -> JointPiece:
        return JointPiece(piece.joint_valid[rows],
                          ObserverRun(*(c[valid] for c in piece.velocity)),
                          piece.friction_valid[valid],
                          FrictionRun(*(c[valid] for c in piece.friction)), n,
                          piece.rotation[valid])

    return (part(slice(0, count), slice(0, m), count),
            part(slice(count, None), slice(m, None), piece.count - count))


def _cat_cutting(a: CuttingSeries, b: CuttingSeries) -> CuttingSeries:
    return CuttingSeries(*(np.concatenate([x, y]) for x, y in zip(a, b, strict=True)))


class StreamingEstimator:
    """Observer -> friction -> cutting over pieces of a recording.

    In the ``'detected'`` contact mode the friction takes its entry from the first puncture
    the cutting stage detects: with the causal velocity from the joint sample after the one
    the live pipeline (and `offline.estimate`) would have processed that wrench sample after;
    with the zero-lag velocity from the puncture itself (:func:`.offline.puncture_stamp`, up
    to ``puncture_window`` before its detection). Until that puncture, joint samples that a
    later wrench sample's puncture could still change are held back (and their friction
    computed with no contact, as it is while no entry is known), and with the zero-lag
    velocity the last ``puncture_window + max_wait`` of wrench samples too; a puncture rolls
    the friction and the cutting core back to where it takes effect and runs them on from
    there. Samples are held for at most the wrench stream's lag behind the joints (plus that
    window).

    Args:
        configs: The three stages' parameters.
        zero_lag: The zero-lag velocity (:func:`observer.zero_lag`) instead of the live
            observers'.

    """

    def __init__(self, configs: Configs, *, zero_lag: bool = False) -> None:
        self.configs = configs
        self._bank = TissueBank(configs.friction, configs.cutting, [])
        self._observer: VelocityObserver | ZeroLagStream = (
            ZeroLagStream(configs.observer) if zero_lag else VelocityObserver(configs.observer))
        self._joint_t = np.empty(0)  # stamps of the joint samples not yet covered
        self._joint_r = np.empty(0)  # and their rotation joint's positions (NaN: none)
        if zero_lag:
            configs = configs._replace(friction=configs.friction.for_zero_lag())
            self.configs = configs
        self._friction = FrictionModel(configs.friction)
        self._tracker = ContactTracker(configs.friction)
        self._use_slow = configs.friction.source == 'slow'
        self.core = CuttingEstimator(configs.cutting)
        self._history = 2 * configs.cutting.buffer_capacity + 2
        self._est_t = np.empty(0)
        self._est_v = np.empty((0, 6))
        self._last_est = -np.inf
        self._wrench_t = np.empty(0)
        self._wrench_f = np.empty(0)
        self._last_wrench = -np.inf
        self._entry_on = False
        # 'detected' mode until the entry is known: the held joint samples (their stamps and
        # estimates), the friction model as it was before them, and the last one released
        # (stamp, friction produced).
        self._detecting = configs.friction.contact_mode == 'detected'
        # zero-lag (offline has the future): the contact starts at the puncture itself
        # (offline.puncture_stamp), so a puncture can change the puncture_window (and the
        # estimates' max_wait) before its detection too: that much more is held back
        self._at_puncture = self._detecting and zero_lag
        self._lookback = configs.cutting.puncture_window + configs.cutting.max_wait
        self._held: list[JointPiece] = []
        self._held_t: list[npt.NDArray[np.float64]] = []
        self._before = copy.deepcopy(self._friction) if self._detecting else None
        self._released = (-np.inf, False)
        self._ended = False

    @property
    def pending(self) -> int:
        """Wrench samples added but not yet estimated."""
        return int(self._wrench_t.shape[0])

    def add_joints(self, stamps: npt.ArrayLike, positions: npt.ArrayLike,
                   rotations: npt.ArrayLike | None = None) -> JointPiece:
        """Run the observer and friction over the next joint samples (stamps [s]).

        ``rotations``: the rotation joint's positions [rad] of the same samples (a spinning
        needle's friction takes them; NaN where absent, None: none).

        Returns:
            The estimates of the joint samples now final: these ones (causal velocity, contact
            mode not 'detected'), or the first ones not yet covered whose estimates no later
            sample can change.

        Raises:
            NotStreamableError: An accepted stamp does not increase.

        """
        t = np.asarray(stamps, dtype=np.float64)
        q = np.asarray(positions, dtype=np.float64)
        r = (np.full(t.shape, np.nan) if rotations is None
             else np.asarray(rotations, dtype=np.float64))
        if isinstance(self._observer, VelocityObserver):
            return self._final(t, self._joints(t, r, self._observer.process(t, q)))
        self._joint_t = np.concatenate([self._joint_t, t])
        self._joint_r = np.concatenate([self._joint_r, r])
        return self._given(self._observer.process(t, q))

    def finish_joints(self) -> JointPiece | None:
        """The recording ended: every joint sample still waiting, or None.

        In the 'detected' mode call it again after ``cutting_ready(final=True)``: the samples
        held for a puncture come out then.
        """
        if isinstance(self._observer, ZeroLagStream) and self._observer.waiting:
            return self._given(self._observer.finish())
        piece = self._final(np.empty(0), None)
        return piece if piece.count else None

    def _given(self, vel: ObserverRun) -> JointPiece:
        count = vel.valid.shape[0]
        t, self._joint_t = self._joint_t[:count], self._joint_t[count:]
        r, self._joint_r = self._joint_r[:count], self._joint_r[count:]
        return self._final(t, self._joints(t, r, vel))

    def _v_rel(self, vel: ObserverRun) -> npt.NDArray[np.float64]:
        return vel.velocity_slow if self._use_slow else vel.velocity_fast

    def _joints(self, t: npt.NDArray[np.float64], r: npt.NDArray[np.float64],
                vel: ObserverRun) -> JointPiece:
        ok = vel.valid
        vel_ok = ObserverRun(*(column[ok] for column in vel))  # type: ignore[arg-type]
        est_t, rotation = t[ok], r[ok]
        fr = self._friction.process(est_t, self._v_rel(vel_ok),
                                    self._tracker.contact_lengths(vel_ok.position),
                                    vel_ok.position, rotation)
        piece = JointPiece(ok, vel_ok, fr.valid, fr, t.shape[0], rotation)
        self._push(est_t, piece)
        return piece

    def _push(self, est_t: npt.NDArray[np.float64], piece: JointPiece) -> None:
        """Add a piece's estimates to the cutting stage's window."""
        vel, fr, f_ok = piece.velocity, piece.friction, piece.friction_valid
        stamps_ok = est_t[f_ok]
        if stamps_ok.size:
            if not (stamps_ok[0] > self._last_est and (np.diff(stamps_ok) > 0).all()):
                raise NotStreamableError('joint stamps do not increase')
            self._last_est = float(stamps_ok[-1])
            rows = np.stack([vel.position[f_ok], vel.velocity_fast[f_ok],
                             vel.velocity_slow[f_ok], vel.acceleration[f_ok],
                             fr.force[f_ok], fr.contact_length[f_ok]], axis=1)
            self._est_t = np.concatenate([self._est_t, stamps_ok])
            self._est_v = np.concatenate([self._est_v, rows])

    # --- 'detected' mode: holding back, rolling back -------------------------------------------

    def _final(self, t: npt.NDArray[np.float64], piece: JointPiece | None) -> JointPiece:
        """What is final of the held samples and this piece (all of it unless detecting)."""
        if piece is not None:
            if not self._held and not (self._detecting and self._tracker.entry_position is None
                                       and not self._ended):
                return piece
            self._held.append(piece)
            self._held_t.append(t)
        if not self._held:
            return empty_piece()
        held, stamps = cat_pieces(self._held), np.concatenate(self._held_t)
        count = held.count
        if self._detecting and self._tracker.entry_position is None and not self._ended:
            # a puncture at a wrench sample not estimated yet (at t_k or later) changes the
            # friction from the first joint sample at or after t_k - stamp_tolerance on
            bound = (self._wrench_t[0] if self._wrench_t.size else self._last_wrench) \
                - self.configs.cutting.stamp_tolerance
            free = (stamps < bound) | ~held.joint_valid
            count = int(np.argmin(free)) if not free.all() else count
        out, rest = split_piece(held, count)
        self._held = [rest] if rest.count else []
        self._held_t = [stamps[count:]] if rest.count else []
        if count and self._before is not None and self._tracker.entry_position is None:
            vel = out.velocity  # the friction model as it is after the released samples
            self._before.process(stamps[:count][out.joint_valid], self._v_rel(vel),
                                 self._tracker.contact_lengths(vel.position), vel.position,
                                 out.rotation)
            valid = np.flatnonzero(out.joint_valid)
            if valid.size:
                self._released = (float(stamps[valid[-1]]), bool(out.friction_valid[-1]))
        return out

    def _entry_after(self, wrench_stamp: float, final: bool) -> int:
        """Held samples before the first one a puncture at this wrench stamp changes.

        The live pipeline processes a wrench sample after the first joint sample that brings
        an estimate at or after its stamp, or after which its wait has run out; the entry
        counts from the next joint sample on.
        """
        held = cat_pieces(self._held)
        stamps = np.concatenate(self._held_t)
        cfg = self.configs.cutting
        produced = np.zeros(held.count, dtype=bool)
        produced[np.flatnonzero(held.joint_valid)[held.friction_valid]] = True
        last_t, last_ok = self._released
        t = np.concatenate([[last_t], stamps])
        ok = np.concatenate([[last_ok], produced])
        after = np.concatenate([stamps, [np.inf if final else -np.inf]])
        with np.errstate(invalid='ignore'):
            ready = (ok & (wrench_stamp <= t + cfg.stamp_tolerance)) \
                | (wrench_stamp + cfg.max_wait < after)
        return int(np.argmax(ready)) if ready.any() else held.count

    def _punctured(self, first: int, count: int, before: CuttingEstimator, final: bool,
                   probe: CuttingSeries) -> CuttingSeries:
        """The first puncture at queued wrench sample ``first``: the entry takes effect.

        The cutting core goes back to ``before``. Causal: it runs to that sample, the friction
        of the held samples is run again from the joint sample after it, then the rest of the
        ``count`` ready samples are estimated with it. Zero-lag: the friction is run again from
        the puncture itself (``probe``: the first run of these samples, up to the puncture at
        least), then all ``count`` samples.
        """
        entry = self.core.entry_detected_position
        assert entry is not None and self._before is not None
        self.core = before
        held, stamps = cat_pieces(self._held), np.concatenate(self._held_t)
        if self._at_puncture:
            head = None
            at = puncture_stamp(self._wrench_t[:probe.valid.shape[0]], probe,
                                self.configs.cutting.puncture_window)
            split = int(np.searchsorted(stamps[held.joint_valid], at))
        else:
            head = self._cut(0, first + 1)
            split = int(held.joint_valid[:self._entry_after(float(self._wrench_t[first]),
                                                            final)].sum())
        self._tracker.set_entry(entry)
        vel = held.velocity
        contact = self._tracker.contact_lengths(vel.position)
        contact[:split] = 0.0
        self._friction = self._before
        self._before = None
        fr = self._friction.process(stamps[held.joint_valid], self._v_rel(vel), contact,
                                    vel.position, held.rotation)
        dropped = int(held.friction_valid.sum())
        if dropped:
            self._est_t, self._est_v = self._est_t[:-dropped], self._est_v[:-dropped]
        self._last_est = float(self._est_t[-1]) if self._est_t.size else -np.inf
        held = held._replace(friction_valid=fr.valid, friction=fr)
        self._push(stamps[held.joint_valid], held)
        self._held, self._held_t = [held], [stamps]
        if head is None:
            return self._cut(0, count)
        if first + 1 == count:
            return head
        return _cat_cutting(head, self._cut(first + 1, count))

    # --- wrench samples ------------------------------------------------------------------------

    def add_wrenches(self, stamps: npt.ArrayLike, force_z: npt.ArrayLike) -> None:
        """Queue the next wrench samples (stamps [s], force.z [N]).

        Raises:
            NotStreamableError: A stamp is not finite or decreases.

        """
        t = np.asarray(stamps, dtype=np.float64)
        if not t.size:
            return
        self._last_wrench = check_wrench_stamps(t, self._last_wrench)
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
        if final:
            self._ended = True
        if count == 0:
            return None
        detecting = self._detecting and self._tracker.entry_position is None
        before = copy.deepcopy(self.core) if detecting else None
        # zero-lag, no entry yet: the last lookback of samples is only probed for a puncture
        # (by a copy of the core); they are given out once no later puncture can change them
        # (its contact starts at most puncture_window before it, estimates reach max_wait)
        given = count
        if before is not None and self._at_puncture and not final:
            given = int(np.searchsorted(t[:count], t[count - 1] - self._lookback))
        cut = self._cut(0, given) if given else None
        if given < count and self.core.entry_detected_position is None:
            kept = self.core
            self.core = copy.deepcopy(kept)
            probe = self._cut(given, count)
            if self.core.entry_detected_position is not None:  # its entry is run below
                cut = probe if cut is None else _cat_cutting(cut, probe)
            else:
                self.core = kept
                count = given
                if cut is None:
                    return None
        assert cut is not None
        counts = cut.puncture_count[cut.valid]
        if before is not None and self.core.entry_detected_position is not None:
            first = int(np.flatnonzero(cut.valid)[np.argmax(counts > 0)])
            cut = self._punctured(first, count, before, final, cut)
            counts = cut.puncture_count[cut.valid]
        last = int(np.searchsorted(self._est_t, t[count - 1] + max_wait, side='right'))
        keep = max(0, last - self._history)
        self._est_t, self._est_v = self._est_t[keep:], self._est_v[keep:]
        self._wrench_t, self._wrench_f = t[count:], self._wrench_f[count:]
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
        # the 1-sigma of the one model (a bank of one hypothesis, continuing)
        cut = self._bank.merge(cut, self._bank.run(t[:count], cut, []))
        return WrenchPiece(count, cut, entry)

    def _cut(self, lo: int, hi: int) -> CuttingSeries:
        """The cutting core over queued wrench samples lo..hi-1 (with the estimates in)."""
        t = self._wrench_t
        stamps, values = self._est_t, self._est_v
        first = int(np.searchsorted(stamps, t[lo] + self.configs.cutting.max_wait,
                                    side='right'))
        s0 = max(0, first - self._history)
        return cutting_batch.run(self.configs.cutting, t[lo:hi], self._wrench_f[lo:hi],
                                 cutting_batch.EstimateSeries(
                                     stamps[s0:], *(values[s0:, k] for k in range(6))),
                                 estimator=self.core)
