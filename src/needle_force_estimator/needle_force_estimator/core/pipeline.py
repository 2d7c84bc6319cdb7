"""The estimator stages as the nodes and the offline tools run them (pure Python, no rclpy).

* :class:`FrictionStage`: velocity sample -> contact length -> friction model.
* :class:`CuttingStage`: estimate buffer + cutting core + the wrench samples held while their
  estimate is not in yet (live nodes only; offline every estimate is already there).
* :class:`EstimatorPipeline`: observer -> friction -> cutting in one object, the core of
  ``needle_pipeline`` and of ``process_bag``'s per-sample path.
* :class:`TissueChoice`: with no tissue state known, the papers' friction model or the rigid
  tissue's, chosen by their tip forces where the tip is free or its force bounded (per
  sample, and over the outputs of a run with each model).

A *token* travels with each wrench sample (the node's message header) so outputs go out stamped
with their input's stamp, in input order.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from .contact import ContactTracker
from .cutting import CuttingEstimator
from .cutting_batch import CuttingSeries
from .cutting_config import CuttingConfig, CuttingOutput
from .estimate_buffer import EstimateBuffer, EstimateStatus
from .friction import FrictionModel
from .friction_config import FrictionConfig, FrictionOutput, FrictionRun
from .observer import VelocityObserver
from .observer_config import ObserverConfig, ObserverOutput


class FrictionStage:
    """Friction estimate for each velocity sample (``friction_estimator``'s core).

    With no tissue state known (:attr:`FrictionConfig.chooses_tissue`) it runs two models: the
    papers' (the default's fallback) and the rigid tissue's (:meth:`FrictionConfig.
    still_tissue`); :attr:`still` says which one :meth:`update` returns (the pipeline sets it
    from its :class:`TissueChoice`; alone, as ``friction_estimator``, it stays False).

    Args:
        config: Friction parameters (model, contact mode, velocity source).

    """

    def __init__(self, config: FrictionConfig, *, choosing: bool = False) -> None:
        """Create the model(s) and the contact tracker (``choosing``: the pipeline's choice)."""
        self._choosing = choosing
        self.contact = ContactTracker(config)
        self._configure(config)

    def _configure(self, config: FrictionConfig) -> None:
        self.config = config
        self.model = FrictionModel(config)  # from rest (z = 0)
        self._use_slow = config.source == 'slow'
        self.still_model = FrictionModel(config.still_tissue()) \
            if self._choosing and config.chooses_tissue \
            else None
        self.still = False
        #: the last sample's outputs of the model and of the rigid-tissue one (None: refused,
        #: or no such model)
        self.papers_output: FrictionOutput | None = None
        self.still_output: FrictionOutput | None = None

    def reconfigure(self, config: FrictionConfig) -> None:
        """Apply new parameters: the model restarts from rest; a detected entry is kept."""
        entry = self.contact.entry_position
        self.contact = ContactTracker(config)
        self._configure(config)
        if entry is not None and config.contact_mode == 'detected':
            self.contact.set_entry(entry)

    def update(self, stamp: float, velocity: ObserverOutput) -> FrictionOutput | None:
        """Friction at a velocity sample, or None if the model refused it (non-finite input)."""
        v_rel = velocity.velocity_slow if self._use_slow else velocity.velocity_fast
        contact = self.contact.contact_length(velocity.position)
        output = self.model.update(stamp, v_rel, contact, velocity.position)
        self.papers_output = output
        if self.still_model is None:
            return output
        self.still_output = self.still_model.update(stamp, velocity.velocity_fast, contact,
                                                    velocity.position)
        return self.still_output if self.still and output is not None else output


def in_contact(valid: npt.ArrayLike, stale: npt.ArrayLike, papers_friction: npt.ArrayLike,
               still_friction: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Fresh wrench samples with the shaft in contact: the tissue choice's evidence.

    In contact: either model's friction is not 0 (out of contact both are exactly 0).
    """
    return (np.asarray(valid, dtype=bool) & ~np.asarray(stale, dtype=bool)
            & ((np.asarray(papers_friction) != 0.0) | (np.asarray(still_friction) != 0.0)))


def tip_free(valid: npt.ArrayLike, stale: npt.ArrayLike, tip_depth: npt.ArrayLike,
             max_depth: npt.ArrayLike, papers_friction: npt.ArrayLike,
             still_friction: npt.ArrayLike, friction: FrictionConfig,
             cutting: CuttingConfig) -> npt.NDArray[np.bool_]:
    """Wrench samples whose force is friction only: the shaft in contact with the tip free.

    In contact (:func:`in_contact`), and the tip either ``tip_free_margin`` behind the deepest
    point it reached (it cuts and presses nothing there: its tip zone has let go, and tissue
    dragged along has not brought uncut material to it) or through the far face
    (``tip_depth`` beyond ``tissue_thickness``), so ``F_int`` is the friction and the inertia's
    error. Fresh estimates only.
    """
    depth = np.asarray(tip_depth)
    through = (depth > friction.tissue_thickness + cutting.track_tolerance) \
        if friction.tissue_thickness > 0.0 else False
    return (in_contact(valid, stale, papers_friction, still_friction)
            & ((depth < np.asarray(max_depth) - friction.tip_free_margin) | through))


def tip_bound_excess(tip: npt.ArrayLike, backing: npt.ArrayLike,
                     reference: npt.ArrayLike) -> FloatArray:
    """How far a tip force lies outside what a tip can do, where the tip is not free [N].

    A tip force is never negative (the tissue at the tip resists the needle; it does not pull
    it in), and while the needle backs out of the deepest point (``backing``) its tip zone
    unloads: the force is not above the one at the deepest point (``reference``, NaN: none
    yet; a negative one counts as 0). A friction model that turns too late at a reversal
    (the papers' on tissue that does not move) leaves a negative tip force; one that turns
    too early (the rigid tissue's on dragged tissue) leaves a tip force that rises as the
    needle backs out. The rest of the error hides in the tip force, so this is a lower bound
    of the model's error there.
    """
    tip = np.asarray(tip, dtype=float)
    reference = np.asarray(reference, dtype=float)
    with np.errstate(invalid='ignore'):
        above = np.where(np.asarray(backing, dtype=bool) & np.isfinite(reference),
                         np.maximum(tip - np.maximum(reference, 0.0), 0.0), 0.0)
        return np.where(tip < 0.0, tip, above)


class TissueChoice:
    """The friction model of a tissue nobody identified: the papers' or the rigid tissue's.

    With no tissue state known the tissue may move with the needle, and the suite's
    displacement-driven model without a tissue state is then worse than the papers' (up to 2x
    on dragged tissue); on tissue that does not move it is 10x better. Each model is scored by
    its tip force, where the tip force is known or bounded:

    * where the tip is free (:func:`tip_free`) the interaction force is all friction, so the
      tip force is the friction error: its square counts;
    * elsewhere in contact the tip force is bounded (:func:`tip_bound_excess`): never
      negative, and while the needle backs out of the deepest point (``track_tolerance``
      behind it, until the tip is free) not above its value at the deepest point; the square
      of the excess counts. This holds the reversal at the end of an insertion, where the two
      models differ most and the tip is not yet free.

    The samples counted are the tip-free ones and the backing-out ones. Until the needle
    first backs out of the deepest point (the tip ``backing_margin`` behind it, in contact) or
    the first sample is counted, the rigid-tissue model serves: before the first reversal a
    tissue that moves and one that does not give the same sliding friction, and in a hold the
    papers' velocity-driven bristles climb to static friction while the rigid-tissue model
    holds the deflection (on every reference bag it is at least as good there, in a hold 3-8x
    better). From then on the evidence chooses, starting with the papers' model: once
    ``still_tissue_samples`` samples are in, the rigid-tissue model is taken while its sum of
    squares is below ``still_tissue_ratio`` times the papers', and left when it exceeds
    theirs. Causal (live, and ``--causal`` offline): each
    wrench sample's choice uses that sample and the ones before it; :meth:`update` (a sample)
    and :meth:`choose` (arrays, continuing) give the same choice bit for bit. Offline with the
    zero-lag velocity (non-causal already) one model serves the whole recording, the one all
    its evidence chooses (:attr:`whole_recording`): the retraction's evidence then serves the
    insertion before it.

    Args:
        friction: Friction parameters (``still_tissue_samples``, ``still_tissue_ratio``,
            ``backing_margin``, ``tip_free_margin``, ``tissue_thickness``).
        cutting: Cutting parameters (``track_tolerance``).

    """

    def __init__(self, friction: FrictionConfig, cutting: CuttingConfig) -> None:
        """Start with the rigid-tissue model until the first reversal, and no evidence."""
        self._friction = friction
        #: the cutting parameters it reads (``track_tolerance``)
        self.cutting = cutting
        #: the evidence's choice (from the first reversal or evidence on)
        self.evidence_still = False
        #: whether the needle has backed out of the deepest point, or evidence was counted
        self.backed = False
        #: samples counted, and of them the tip-free ones
        self.samples = 0
        self.free_samples = 0
        self.papers_squares = 0.0
        self.still_squares = 0.0
        #: each model's tip force at the last sample at the deepest point (NaN: none yet)
        self.papers_reference = math.nan
        self.still_reference = math.nan

    def update(self, output: CuttingOutput, estimate_stale: bool,
               still_friction: float) -> CuttingOutput:
        """Take one cutting output (made with the papers' friction); return the chosen one.

        Args:
            output: The cutting estimator's output at a wrench sample.
            estimate_stale: Whether its estimate was stale.
            still_friction: The rigid-tissue model's friction at that wrench stamp [N].

        """
        still_residual = output.interaction_force - still_friction
        papers_residual = output.cutting_force
        if (math.isfinite(still_residual) and math.isfinite(papers_residual)
                and in_contact(True, estimate_stale, output.friction_force, still_friction)):
            if output.tip_depth < output.max_depth - self._friction.backing_margin:
                self.backed = True
            if tip_free(True, False, output.tip_depth, output.max_depth, output.friction_force,
                        still_friction, self._friction, self.cutting):
                self.samples += 1
                self.free_samples += 1
                self._add(papers_residual, still_residual)
            else:
                backing = output.tip_depth < output.max_depth - self.cutting.track_tolerance
                papers_excess, still_excess = (float(e) for e in tip_bound_excess(
                    (papers_residual, still_residual), backing,
                    (self.papers_reference, self.still_reference)))
                if output.tip_depth >= output.max_depth:
                    self.papers_reference = papers_residual
                    self.still_reference = still_residual
                if backing:
                    self.samples += 1
                self._add(papers_excess, still_excess)
            self.backed = self.backed or self.samples > 0
        if not self.still or not math.isfinite(still_friction) or (
                output.friction_force == 0.0 and still_friction == 0.0):
            # (no rigid-tissue estimate at this stamp: the papers'; out of contact both are 0)
            return output
        return output._replace(friction_force=still_friction, cutting_force=still_residual)

    @property
    def still(self) -> bool:
        """Whether the rigid-tissue model serves now (the next sample's friction too)."""
        return self.evidence_still or not self.backed

    def _add(self, papers_error: float, still_error: float) -> None:
        """One sample's errors into the sums, and the choice they make."""
        self.papers_squares += papers_error * papers_error
        self.still_squares += still_error * still_error
        if self.samples >= self._friction.still_tissue_samples and \
                self.still_squares < self._friction.still_tissue_ratio * self.papers_squares:
            self.evidence_still = True
        elif self.still_squares > self.papers_squares:
            self.evidence_still = False

    @property
    def whole_recording(self) -> bool:
        """The choice for a whole recording from all its evidence (offline, non-causal).

        True (the rigid tissue's model throughout) when ``still_tissue_samples`` samples were
        counted and the rigid model's sum of squares over the evidence is below
        ``still_tissue_ratio`` times the papers'.
        """
        return (self.samples >= self._friction.still_tissue_samples
                and self.still_squares < self._friction.still_tissue_ratio
                * self.papers_squares)

    def summary(self, candidate: str = "rigid tissue's") -> str:
        """The evidence in a line: samples and each model's error RMS over them [mN]."""
        n = max(self.samples, 1)
        return (f'{self.samples} samples ({self.free_samples} tip-free, '
                f'{self.samples - self.free_samples} behind the deepest point), error RMS '
                f'papers\' model '
                f'{1e3 * math.sqrt(self.papers_squares / n):.1f} mN, {candidate} '
                f'{1e3 * math.sqrt(self.still_squares / n):.1f} mN')

    def choose(self, papers: CuttingSeries, still: CuttingSeries) -> npt.NDArray[np.bool_]:
        """:meth:`update` over the outputs of a run with each model: True where it is still.

        The two runs differ only in the friction (and so the tip force); the state carries on
        to the next call.
        """
        papers_residual = papers.cutting_force
        still_residual = still.cutting_force
        n = papers_residual.shape[0]
        with np.errstate(invalid='ignore'):
            scored = in_contact(papers.valid & still.valid, papers.estimate_stale,
                                papers.friction_force, still.friction_force) \
                & np.isfinite(still_residual) & np.isfinite(papers_residual)
            free = scored & tip_free(True, False, papers.tip_depth, papers.max_depth,
                                     papers.friction_force, still.friction_force,
                                     self._friction, self.cutting)
            bounded = scored & ~free
            backing = bounded & (papers.tip_depth
                                 < papers.max_depth - self.cutting.track_tolerance)
            deepest = bounded & (papers.tip_depth >= papers.max_depth)
            behind = scored & (papers.tip_depth
                               < papers.max_depth - self._friction.backing_margin)
        if not scored.any():
            return np.full(n, self.still)
        index = np.arange(n)
        # the reference a sample sees: the last deepest sample before it (or the carried one)
        last_deepest = np.maximum.accumulate(np.where(deepest, index, -1))
        before = np.concatenate(([-1], last_deepest[:-1]))
        errors = []
        for residual, carried in ((papers_residual, self.papers_reference),
                                  (still_residual, self.still_reference)):
            reference = np.where(before >= 0, residual[np.maximum(before, 0)], carried)
            error = np.where(free, residual,
                             np.where(bounded, tip_bound_excess(residual, backing, reference),
                                      0.0))
            errors.append(error)
        counted = free | backing
        samples = self.samples + np.cumsum(counted)
        papers_squares = np.cumsum(np.concatenate((
            [self.papers_squares], np.where(scored, errors[0] * errors[0], 0.0))))[1:]
        still_squares = np.cumsum(np.concatenate((
            [self.still_squares], np.where(scored, errors[1] * errors[1], 0.0))))[1:]
        take = scored & (samples >= self._friction.still_tissue_samples) & (
            still_squares < self._friction.still_tissue_ratio * papers_squares)
        leave = scored & ~take & (still_squares > papers_squares)
        last_take = np.maximum.accumulate(np.where(take, index, -1))
        last_leave = np.maximum.accumulate(np.where(leave, index, -1))
        chosen = np.where((last_take < 0) & (last_leave < 0), self.evidence_still,
                          last_take > last_leave)
        backed = self.backed | (np.cumsum(behind | (samples > 0)) > 0)
        self.backed = bool(backed[-1])
        self.evidence_still = bool(chosen[-1])
        self.samples = int(samples[-1])
        self.free_samples += int(np.count_nonzero(free))
        self.papers_squares = float(papers_squares[-1])
        self.still_squares = float(still_squares[-1])
        if deepest.any():
            last = int(last_deepest[-1])
            self.papers_reference = float(papers_residual[last])
            self.still_reference = float(still_residual[last])
        return chosen | ~backed


def merge_choice(papers: CuttingSeries, still: CuttingSeries,
                 chosen: npt.NDArray[np.bool_]) -> CuttingSeries:
    """The cutting outputs of the chosen model per wrench sample."""
    columns: list[Any] = [np.where(chosen, np.asarray(b), np.asarray(a))
                          for a, b in zip(papers, still, strict=True)]
    return CuttingSeries(*columns)


def friction_choice(wrench_stamps: FloatArray, chosen: npt.NDArray[np.bool_],
                    friction_stamps: FloatArray, before: bool = False) -> npt.NDArray[np.bool_]:
    """Per friction sample: the choice after the last wrench sample stamped before it.

    (As the live pipeline publishes it: a friction sample goes out before the wrench samples
    its estimate completes.) ``before``: the choice carried in from earlier pieces.
    """
    index = np.searchsorted(wrench_stamps, friction_stamps, side='left') - 1
    return np.where(index >= 0, chosen[np.maximum(index, 0)] if chosen.size else before, before)


def merge_friction(papers: FrictionRun, still: FrictionRun,
                   chosen: npt.NDArray[np.bool_]) -> FrictionRun:
    """The friction outputs of the chosen model per sample (where both produced one)."""
    use = chosen & papers.valid & still.valid
    columns: list[Any] = [np.where(use, b, a) if a.dtype != np.bool_ else a
                          for a, b in zip(papers, still, strict=True)]
    return FrictionRun(*columns)


class CuttingResult(NamedTuple):
    """A processed (or dropped) wrench sample."""

    token: Any
    stamp: float
    output: CuttingOutput | None
    status: EstimateStatus


class CuttingStage:
    """Cutting force for each wrench sample, waiting a bounded time for its estimate.

    Args:
        config: Cutting parameters (``max_wait``, ``max_estimate_age``, mass, ...).
        on_entry: Called once with the insertion position of the first detected puncture
            (the friction stage's ``'detected'`` contact mode takes its entry from it).

    """

    def __init__(self, config: CuttingConfig,
                 on_entry: Callable[[float], None] | None = None) -> None:
        """Create the buffer and the estimator."""
        self.config = config
        self.buffer = EstimateBuffer.from_config(config)
        self.estimator = CuttingEstimator(config)
        self._pending: deque[tuple[float, float, Any]] = deque()
        self._on_entry = on_entry
        self._entry_reported = False

    def reconfigure(self, config: CuttingConfig) -> None:
        """Apply new parameters (the bias, the cut track and the puncture history are kept)."""
        self.config = config
        self.estimator.reconfigure(config)

    @property
    def pending(self) -> int:
        """Wrench samples held, waiting for their estimate."""
        return len(self._pending)

    def add_wrench(self, stamp: float, force_z: float, token: Any) -> None:
        """Queue a wrench sample; :meth:`process` emits it when its estimate is in."""
        self._pending.append((stamp, force_z, token))

    def process(self, now: float | None) -> list[CuttingResult]:
        """Emit every queued sample whose estimate is ready (or whose wait ran out).

        Args:
            now: Current time [s] on the stamps' clock; None = offline, never wait.

        Returns:
            Results in input order; ``output`` None marks a dropped sample (non-finite force,
            missing estimate, or a stamp not after the previous one) for the caller to count.

        """
        results: list[CuttingResult] = []
        while self._pending:
            stamp, force_z, token = self._pending[0]
            estimate = self.buffer.interpolate(stamp, now=now)
            if estimate.status is EstimateStatus.WAIT:
                break
            self._pending.popleft()
            output = None
            if estimate.status is not EstimateStatus.MISSING:
                output = self.estimator.update_estimate(stamp, force_z, estimate)
            results.append(CuttingResult(token, stamp, output, estimate.status))
            if (not self._entry_reported and self._on_entry is not None
                    and self.estimator.entry_detected_position is not None):
                self._entry_reported = True
                self._on_entry(self.estimator.entry_detected_position)
        return results


class EstimatorPipeline:
    """Observer -> friction -> cutting in one object (``needle_pipeline``, ``process_bag``).

    With no tissue state known it also makes the :class:`TissueChoice`: the papers' friction
    goes into the cutting stage's buffer, the rigid tissue's into a second one alike, and each
    cutting output comes out with the chosen model's friction (the friction stage follows the
    choice from the next sample on).

    Args:
        observer: Observer parameters.
        friction: Friction parameters.
        cutting: Cutting parameters.

    """

    def __init__(self, observer: ObserverConfig, friction: FrictionConfig,
                 cutting: CuttingConfig) -> None:
        """Create the three stages."""
        self.observer = VelocityObserver(observer)
        self.friction = FrictionStage(friction, choosing=True)
        self.cutting = CuttingStage(cutting, on_entry=self._entry_detected)
        self._choice_for(friction)

    def _choice_for(self, friction: FrictionConfig) -> None:
        self.choice = TissueChoice(friction, self.cutting.config) if friction.chooses_tissue \
            else None
        self._still_buffer = EstimateBuffer.from_config(self.cutting.config) \
            if self.choice is not None else None

    def reconfigure_friction(self, config: FrictionConfig) -> None:
        """New friction parameters: the model(s) and the tissue choice start again."""
        self.friction.reconfigure(config)
        self._choice_for(config)

    def reconfigure_cutting(self, config: CuttingConfig) -> None:
        """New cutting parameters, the state kept as :meth:`CuttingStage.reconfigure` keeps it.

        The tissue choice keeps its evidence and takes the new ``track_tolerance``.
        """
        self.cutting.reconfigure(config)
        if self.choice is not None:
            self.choice.cutting = config

    def _entry_detected(self, position: float) -> None:
        if self.friction.config.contact_mode == 'detected':
            self.friction.contact.set_entry(position)

    def on_joint(self, stamp: float, position_joint: float
                 ) -> tuple[ObserverOutput | None, FrictionOutput | None]:
        """Process a joint sample; returns the velocity and friction estimates (None = dropped)."""
        velocity = self.observer.update(stamp, position_joint)
        if velocity is None:
            return None, None
        friction = self.friction.update(stamp, velocity)
        if friction is not None:
            papers = friction.force
            still = self.friction.still_output
            if self._still_buffer is not None and still is not None \
                    and self.friction.papers_output is not None:
                papers = self.friction.papers_output.force  # the cutting buffer: the papers'
                self._still_buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                        velocity.velocity_slow, velocity.acceleration,
                                        still.force, still.contact_length)
            self.cutting.buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                     velocity.velocity_slow, velocity.acceleration,
                                     papers, friction.contact_length)
        return velocity, friction

    def on_wrench(self, stamp: float, force_z: float, token: Any,
                  now: float | None) -> list[CuttingResult]:
        """Queue a wrench sample and return every sample now ready."""
        if not (math.isfinite(stamp) and math.isfinite(force_z)):
            return [CuttingResult(token, stamp, None, EstimateStatus.MISSING)]
        self.cutting.add_wrench(stamp, force_z, token)
        return self.process(now)

    def process(self, now: float | None) -> list[CuttingResult]:
        """Every queued wrench sample now ready (:meth:`CuttingStage.process`), chosen."""
        results = self.cutting.process(now)
        if self.choice is None or self._still_buffer is None:
            return results
        chosen = []
        for result in results:
            if result.output is not None:
                estimate = self._still_buffer.interpolate(result.stamp, now=now)
                result = result._replace(output=self.choice.update(
                    result.output, result.output.estimate_stale, estimate.friction_force))
            chosen.append(result)
        self.friction.still = self.choice.still
        return chosen
