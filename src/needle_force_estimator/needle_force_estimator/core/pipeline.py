"""The estimator stages as the nodes and the offline tools run them (pure Python, no rclpy).

* :class:`FrictionStage`: velocity sample -> contact length -> friction model.
* :class:`CuttingStage`: estimate buffer + cutting core + the wrench samples held while their
  estimate is not in yet (live nodes only; offline every estimate is already there).
* :class:`EstimatorPipeline`: observer -> friction -> cutting in one object, the core of
  ``needle_pipeline`` and of ``process_bag``'s per-sample path.
* :class:`TissueChoice`: with no tissue state known, the papers' friction model or one of the
  suite's (the rigid tissue's, tissue states), chosen by their tip forces where the tip is
  free or its force bounded (per sample, and over the outputs of a run with each model).

A *token* travels with each wrench sample (the node's message header) so outputs go out stamped
with their input's stamp, in input order.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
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
from .friction_config import (
    SEARCH_PARSIMONY,
    SWITCH_SHARE,
    FrictionConfig,
    FrictionOutput,
    tissue_candidates,
    tissue_name,
)
from .observer import VelocityObserver
from .observer_config import ObserverConfig, ObserverOutput


class FrictionStage:
    """Friction estimate for each velocity sample (``friction_estimator``'s core).

    With no tissue state known (:attr:`FrictionConfig.chooses_tissue`) and ``choosing`` (the
    pipeline) it also runs the tissue choice's candidates beside the papers' model (the
    default's fallback): the rigid tissue's and the live grid of tissue states
    (:func:`~.friction_config.tissue_candidates`); :attr:`chosen` says which one
    :meth:`update` returns (-1: the papers'; the pipeline sets it from its
    :class:`TissueChoice`; alone, as ``friction_estimator``, there are no candidates).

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
        self.candidates = [FrictionModel(c) for c in tissue_candidates(config, live=True)] \
            if self._choosing and config.chooses_tissue else []
        self.chosen = -1
        #: the last sample's outputs of the papers' model and of each candidate (None:
        #: refused)
        self.papers_output: FrictionOutput | None = None
        self.candidate_outputs: list[FrictionOutput | None] = []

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
        if not self.candidates:
            return output
        self.candidate_outputs = [model.update(stamp, velocity.velocity_fast, contact,
                                               velocity.position)
                                  for model in self.candidates]
        chosen = self.candidate_outputs[self.chosen] if self.chosen >= 0 else None
        return chosen if chosen is not None and output is not None else output


def in_contact(valid: npt.ArrayLike, stale: npt.ArrayLike,
               *frictions: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Fresh wrench samples with the shaft in contact: the tissue choice's evidence.

    In contact: any model's friction (``frictions``: one per model) is not 0 (out of contact
    all are exactly 0).
    """
    touching = np.logical_or.reduce([np.asarray(f) != 0.0 for f in frictions])
    return np.asarray(valid, dtype=bool) & ~np.asarray(stale, dtype=bool) & touching


def _free_depth(tip_depth: npt.ArrayLike, max_depth: npt.ArrayLike, friction: FrictionConfig,
                cutting: CuttingConfig) -> npt.NDArray[np.bool_]:
    """The tip free by its depth: ``tip_free_margin`` behind the deepest point, or through."""
    depth = np.asarray(tip_depth)
    through = (depth > friction.tissue_thickness + cutting.track_tolerance) \
        if friction.tissue_thickness > 0.0 else False
    return np.asarray((depth < np.asarray(max_depth) - friction.tip_free_margin) | through)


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
    return (in_contact(valid, stale, papers_friction, still_friction)
            & _free_depth(tip_depth, max_depth, friction, cutting))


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
    """The friction model of a tissue nobody identified: the papers' or one of the suite's.

    With no tissue state known the tissue may move with the needle, and the suite's
    displacement-driven model without a tissue state is then worse than the papers' (up to 2x
    on dragged tissue); on tissue that does not move it is 10x better. The candidates
    (``candidates``; by default :func:`~.friction_config.tissue_candidates` live: the rigid
    tissue's and 12 tissue states) run beside the papers' model, and each is scored by its tip
    force, where the tip force is known or bounded:

    * where the tip is free (:func:`tip_free`) the interaction force is all friction, so the
      tip force is the friction error: its square counts;
    * elsewhere in contact the tip force is bounded (:func:`tip_bound_excess`): never
      negative, and while the needle backs out of the deepest point (``track_tolerance``
      behind it, until the tip is free) not above its value at the deepest point; the square
      of the excess counts. This holds the reversal at the end of an insertion, where the
      models differ most and the tip is not yet free.

    The samples counted are the tip-free ones and the backing-out ones. Until the needle
    first backs out of the deepest point (the tip ``backing_margin`` behind it, in contact) or
    the first sample is counted, the rigid-tissue model (candidate 0) serves: before the first
    reversal a tissue that moves and one that does not give the same sliding friction, and in
    a hold the papers' velocity-driven bristles climb to static friction while the
    rigid-tissue model holds the deflection (on every reference bag it is at least as good
    there, in a hold 3-8x better). From then on the evidence chooses: once
    ``still_tissue_samples`` samples are in, the candidate with the smallest sum of squares
    (the rigid tissue's weighted by :data:`~.friction_config.SEARCH_PARSIMONY`) serves if its
    sum is below ``still_tissue_ratio`` times the papers'; else the papers' model. The one
    serving stays while its sum is below that, unless another's (weighted) is below
    :data:`~.friction_config.SWITCH_SHARE` of its own. Causal (live, and ``--causal``
    offline): each wrench sample's choice uses that sample and the ones before it;
    :meth:`update` (a sample) and :meth:`choose` (arrays, continuing) give the same choice bit
    for bit. Offline with the zero-lag velocity (non-causal already) one model serves the
    whole recording, the one all its evidence chooses (:attr:`whole_recording`, one candidate
    per choice): the retraction's evidence then serves the insertion before it.

    Args:
        friction: Friction parameters (``still_tissue_samples``, ``still_tissue_ratio``,
            ``backing_margin``, ``tip_free_margin``, ``tissue_thickness``).
        cutting: Cutting parameters (``track_tolerance``).
        candidates: The candidates' friction parameters (None: the live ones).

    """

    def __init__(self, friction: FrictionConfig, cutting: CuttingConfig,
                 candidates: Sequence[FrictionConfig] | None = None) -> None:
        """Start with the rigid-tissue model until the first reversal, and no evidence."""
        self._friction = friction
        #: the cutting parameters it reads (``track_tolerance``)
        self.cutting = cutting
        #: the candidates' friction parameters, the rigid tissue's first
        self.candidates = list(tissue_candidates(friction, live=True) if candidates is None
                               else candidates)
        count = len(self.candidates)
        #: the model serving now: -1 the papers', i the candidate i
        self.chosen = 0
        #: the evidence's choice (serving once the needle has backed out)
        self.evidence = -1
        #: whether the needle has backed out of the deepest point, or evidence was counted
        self.backed = False
        #: samples counted, and of them the tip-free ones
        self.samples = 0
        self.free_samples = 0
        #: sums of squares: the papers' model's, each candidate's
        self.papers_squares = 0.0
        self.squares = np.zeros(count)
        #: each model's tip force at the last sample at the deepest point (NaN: none yet)
        self.papers_reference = math.nan
        self.references = np.full(count, math.nan)
        self._rank = np.ones(count)
        self._rank[0] = SEARCH_PARSIMONY

    @property
    def still(self) -> bool:
        """Whether one of the suite's models serves now (not the papers')."""
        return self.chosen >= 0

    def update(self, output: CuttingOutput, estimate_stale: bool,
               frictions: npt.ArrayLike) -> CuttingOutput:
        """Take one cutting output (made with the papers' friction); return the chosen one.

        Args:
            output: The cutting estimator's output at a wrench sample.
            estimate_stale: Whether its estimate was stale.
            frictions: Each candidate's friction at that wrench stamp [N].

        """
        frictions = np.asarray(frictions, dtype=float)
        residuals = output.interaction_force - frictions
        papers_residual = output.cutting_force
        if (np.isfinite(residuals).all() and math.isfinite(papers_residual)
                and in_contact(True, estimate_stale, output.friction_force, *frictions)):
            if output.tip_depth < output.max_depth - self._friction.backing_margin:
                self.backed = True
            if _free_depth(output.tip_depth, output.max_depth, self._friction, self.cutting):
                self.samples += 1
                self.free_samples += 1
                self._add(papers_residual, residuals)
            else:
                backing = output.tip_depth < output.max_depth - self.cutting.track_tolerance
                papers_excess = float(tip_bound_excess(papers_residual, backing,
                                                       self.papers_reference))
                excess = tip_bound_excess(residuals, backing, self.references)
                if output.tip_depth >= output.max_depth:
                    self.papers_reference = papers_residual
                    self.references = residuals
                if backing:
                    self.samples += 1
                self._add(papers_excess, excess)
            self.backed = self.backed or self.samples > 0
            self.evidence = self._decide(self.evidence)
            self.chosen = self.evidence if self.backed else 0
        chosen = self.chosen
        if chosen < 0 or not math.isfinite(frictions[chosen]) or (
                output.friction_force == 0.0 and frictions[chosen] == 0.0):
            # (no candidate estimate at this stamp: the papers'; out of contact all are 0)
            return output
        return output._replace(friction_force=float(frictions[chosen]),
                               cutting_force=float(residuals[chosen]))

    def _add(self, papers_error: float, errors: FloatArray) -> None:
        """One sample's errors into the sums."""
        self.papers_squares += papers_error * papers_error
        self.squares = self.squares + errors * errors

    def _decide(self, current: int) -> int:
        """The evidence's choice (-1: the papers'), ``current`` serving: the class's rule."""
        if self.samples < self._friction.still_tissue_samples:
            return -1
        ranked = self.squares * self._rank
        best = self.best
        limit = self._friction.still_tissue_ratio * self.papers_squares
        if current >= 0 and self.squares[current] < limit \
                and not ranked[best] < SWITCH_SHARE * ranked[current]:
            return current
        return best if self.squares[best] < limit else -1

    @property
    def best(self) -> int:
        """The candidate with the smallest (ranked) sum of squares so far."""
        return int(np.argmin(self.squares * self._rank))

    @property
    def whole_recording(self) -> bool:
        """The choice for a whole recording from all its evidence (offline, non-causal).

        True (:attr:`best` throughout) when ``still_tissue_samples`` samples were counted
        and its sum of squares over the evidence is below ``still_tissue_ratio`` times the
        papers'.
        """
        return self._decide(-1) >= 0

    def summary(self, candidate: str | None = None) -> str:
        """The evidence in a line: samples, the error RMS over them [mN].

        Of the papers' model and of the best candidate (named ``candidate``, else by its
        parameters).
        """
        n = max(self.samples, 1)
        best = self.best
        name = tissue_name(self.candidates[best]) if candidate is None else candidate
        return (f'{self.samples} samples ({self.free_samples} tip-free, '
                f'{self.samples - self.free_samples} behind the deepest point), error RMS '
                f'papers\' model '
                f'{1e3 * math.sqrt(self.papers_squares / n):.1f} mN, {name} '
                f'{1e3 * math.sqrt(self.squares[best] / n):.1f} mN')

    def choose(self, papers: CuttingSeries, candidates: Sequence[CuttingSeries]
               ) -> npt.NDArray[np.int64]:
        """:meth:`update` over the outputs of a run with each model: the model per sample.

        -1: the papers', i: candidate i. The runs differ only in the friction (and so the tip
        force); the state carries on to the next call.
        """
        rows = self._accumulate(papers, candidates)
        if rows is None:
            return np.full(papers.cutting_force.shape[0], self.chosen, dtype=np.int64)
        scored, samples, papers_squares, squares, behind = rows
        evidence = self._decisions(scored, samples, papers_squares, squares)
        backed = self.backed | (np.cumsum(behind | (samples > 0)) > 0)
        chosen = np.where(backed, evidence, 0)
        # (before the first scored sample of this call the carried choice stands)
        chosen[:int(np.argmax(scored))] = self.chosen
        self.evidence = int(evidence[-1])
        self.backed = bool(backed[-1])
        self.chosen = int(chosen[-1])
        return chosen.astype(np.int64)

    def score(self, papers: CuttingSeries, candidates: Sequence[CuttingSeries]) -> None:
        """The runs' evidence into the sums, no choice per sample (the zero-lag search)."""
        self._accumulate(papers, candidates)

    def _accumulate(self, papers: CuttingSeries, candidates: Sequence[CuttingSeries]
                    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64], FloatArray,
                               FloatArray, npt.NDArray[np.bool_]] | None:
        """The runs' evidence into the sums; per row: scored, samples, sums, backed out.

        (None: no row scored.)
        """
        papers_residual = papers.cutting_force
        residuals = np.array([c.cutting_force for c in candidates]).reshape(
            len(candidates), -1)
        n = papers_residual.shape[0]
        valid = papers.valid.copy()
        for c in candidates:
            valid &= c.valid
        with np.errstate(invalid='ignore'):
            scored = in_contact(valid, papers.estimate_stale, papers.friction_force,
                                *(c.friction_force for c in candidates)) \
                & np.isfinite(residuals).all(axis=0) & np.isfinite(papers_residual)
            free = scored & _free_depth(papers.tip_depth, papers.max_depth, self._friction,
                                        self.cutting)
            bounded = scored & ~free
            backing = bounded & (papers.tip_depth
                                 < papers.max_depth - self.cutting.track_tolerance)
            deepest = bounded & (papers.tip_depth >= papers.max_depth)
            behind = scored & (papers.tip_depth
                               < papers.max_depth - self._friction.backing_margin)
        if not scored.any():
            return None
        index = np.arange(n)
        # the reference a sample sees: the last deepest sample before it (or the carried one)
        last_deepest = np.maximum.accumulate(np.where(deepest, index, -1))
        before = np.concatenate(([-1], last_deepest[:-1]))
        seen = before >= 0
        at = np.maximum(before, 0)

        def errors(residual: FloatArray, carried: FloatArray) -> FloatArray:
            reference = np.where(seen, residual[..., at], carried)
            return np.where(free, residual, np.where(
                bounded, tip_bound_excess(residual, backing, reference), 0.0))
        papers_error = errors(papers_residual, np.asarray(self.papers_reference))
        candidate_errors = errors(residuals, self.references[:, None])
        samples = self.samples + np.cumsum(free | backing)
        papers_squares = np.cumsum(np.concatenate((
            [self.papers_squares], np.where(scored, papers_error * papers_error, 0.0))))[1:]
        squares = np.cumsum(np.concatenate((
            self.squares[:, None], np.where(scored, candidate_errors * candidate_errors, 0.0)),
            axis=1), axis=1)[:, 1:]
        self.samples = int(samples[-1])
        self.free_samples += int(np.count_nonzero(free))
        self.papers_squares = float(papers_squares[-1])
        self.squares = squares[:, -1].copy()
        if deepest.any():
            last = int(last_deepest[-1])
            self.papers_reference = float(papers_residual[last])
            self.references = residuals[:, last].copy()
        return scored, samples, papers_squares, squares, behind

    def _decisions(self, scored: npt.NDArray[np.bool_], samples: npt.NDArray[np.int64],
                   papers_squares: FloatArray, squares: FloatArray) -> npt.NDArray[np.int64]:
        """:meth:`_decide` at each scored row from the running sums, carried between."""
        ranked = squares * self._rank[:, None]
        index = np.arange(samples.size)
        best = np.argmin(ranked, axis=0)
        limit = self._friction.still_tissue_ratio * papers_squares
        ready = samples >= self._friction.still_tissue_samples
        best_ok = squares[best, index] < limit
        switch, best_ranked = SWITCH_SHARE * ranked, ranked[best, index]
        out = np.empty(samples.size, dtype=np.int64)
        current = self.evidence
        rows = np.flatnonzero(scored)
        for i in rows.tolist():
            if not ready[i]:
                current = -1
            elif not (current >= 0 and squares[current, i] < limit[i]
                      and not best_ranked[i] < switch[current, i]):
                current = int(best[i]) if best_ok[i] else -1
            out[i] = current
        # unscored rows carry the choice before them
        last = np.maximum.accumulate(np.where(scored, index, -1))
        return np.where(last >= 0, out[np.maximum(last, 0)], self.evidence)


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
    goes into the cutting stage's buffer, the candidates' into a second one alike (one
    interpolation gives them all at a wrench stamp), and each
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
        #: the candidates' frictions beside the velocity estimates (the rigid tissue's in
        #: the friction column, every candidate's in the extra ones)
        self._candidate_buffer = EstimateBuffer.from_config(
            self.cutting.config, extra=len(self.choice.candidates)) \
            if self.choice is not None else None
        self.friction.chosen = self.choice.chosen if self.choice is not None else -1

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
            outputs = self.friction.candidate_outputs
            if self._candidate_buffer is not None and self.friction.papers_output is not None \
                    and outputs and all(o is not None for o in outputs):
                papers = self.friction.papers_output.force  # the cutting buffer: the papers'
                forces = [o.force for o in outputs if o is not None]
                self._candidate_buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                            velocity.velocity_slow, velocity.acceleration,
                                            forces[0], friction.contact_length, extra=forces)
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
        if self.choice is None or self._candidate_buffer is None:
            return results
        chosen = []
        for result in results:
            if result.output is not None:
                frictions = self._candidate_buffer.interpolate_extra(result.stamp, now=now)[1]
                result = result._replace(output=self.choice.update(
                    result.output, result.output.estimate_stale, frictions))
            chosen.append(result)
        self.friction.chosen = self.choice.chosen
        return chosen
