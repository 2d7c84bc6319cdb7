"""The tissue choice: which friction model serves when no tissue state is known (no rclpy).

:class:`TissueChoice` scores the papers' model and the suite's candidates (the rigid tissue's,
tissue states: :func:`~.friction_config.tissue_candidates`) by their tip forces where the tip is
free (:func:`tip_free`) or its force bounded (:func:`tip_bound_excess`), per sample
(:meth:`TissueChoice.update`) and over the outputs of a run with each model
(:meth:`TissueChoice.choose`); while the evidence is too little to choose, the models' mean
weighted by it serves (:data:`AVERAGE`, :func:`model_weights`). The pipeline
(:mod:`.pipeline`) and the offline tools run it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from .cutting_batch import CuttingSeries
from .cutting_config import CuttingConfig, CuttingOutput
from .friction_config import (
    SEARCH_PARSIMONY,
    SWITCH_SHARE,
    FrictionConfig,
    tissue_candidates,
    tissue_name,
)

__all__ = ['AVERAGE', 'TissueChoice', 'in_contact', 'mean_friction', 'model_weights',
           'tip_bound_excess', 'tip_free']

#: :attr:`TissueChoice.chosen` once the needle has backed out but fewer than
#: ``still_tissue_samples`` samples are counted: the mean of every model's friction, each
#: weighted by its evidence so far (:func:`model_weights`). (-1 is the papers' model, i >= 0
#: the candidate i.)
AVERAGE = -2


def model_weights(papers_squares: npt.ArrayLike, squares: npt.ArrayLike,
                  samples: npt.ArrayLike, rank: FloatArray) -> FloatArray:
    """Each model's weight in :data:`AVERAGE`'s mean: rows the papers', then each candidate.

    A model's weight is the likelihood of its evidence with the error level unknown,
    ``S**(-n/2)`` for ``n`` samples counted and ``S`` its sum of squares (the candidates'
    times ``rank``, the rigid tissue's parsimony); normalised. (Gaussian errors, a scale-free
    prior on their level and even odds between the models give it.) Before any sample the
    models weigh the same; as samples come in the best fit takes over, so the mean goes over
    smoothly into the choice. Under these weights the mean is the friction with the least
    expected square error.

    Args:
        papers_squares: The papers' sum of squares, per column (or one).
        squares: Each candidate's, candidates x columns (or one per candidate).
        samples: Samples counted, per column (or one).
        rank: Each candidate's factor on its sum.

    Returns:
        Weights, (1 + candidates) x columns, each column summing to 1.

    """
    sums = np.vstack((np.reshape(np.asarray(papers_squares, dtype=float), (1, -1)),
                      np.reshape(np.asarray(squares, dtype=float), (rank.size, -1))
                      * rank[:, None]))
    log_weights = -0.5 * np.reshape(np.asarray(samples, dtype=float), (1, -1)) \
        * np.log(np.maximum(sums, np.finfo(float).tiny))
    weights = np.exp(log_weights - log_weights.max(axis=0))
    return np.asarray(weights / weights.sum(axis=0))


def mean_friction(weights: FloatArray, papers: npt.ArrayLike,
                  candidates: npt.ArrayLike) -> FloatArray:
    """The models' friction weighted (:func:`model_weights`), per column [N].

    ``papers``: per column; ``candidates``: candidates x columns.
    """
    papers = np.reshape(np.asarray(papers, dtype=float), (1, -1))
    forces = np.vstack((papers, np.reshape(np.asarray(candidates, dtype=float),
                                           (weights.shape[0] - 1, -1))))
    return np.asarray((weights * forces).sum(axis=0))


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
    there, in a hold 3-8x better). From then on the evidence chooses. Until
    ``still_tissue_samples`` samples are in, the models' mean weighted by their evidence so
    far serves (:data:`AVERAGE`, :func:`model_weights`): the first samples of a reversal
    cannot tell the models apart yet, and a choice made on them, or the papers' model, can
    be off by more than the whole spread of the models. Then the candidate with the smallest
    sum of squares (the rigid tissue's weighted by :data:`~.friction_config.SEARCH_PARSIMONY`)
    serves if its sum is below ``still_tissue_ratio`` times the papers'; else the papers'
    model. The one serving stays while its sum is below that, unless another's (weighted) is
    below :data:`~.friction_config.SWITCH_SHARE` of its own. Causal (live, and ``--causal``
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
        #: the model serving now: -1 the papers', i the candidate i, AVERAGE the mean
        self.chosen = 0
        #: the models' weights in the mean while it serves (the papers' first)
        self.weights = np.full(count + 1, 1.0 / (count + 1))
        #: the weights per row of the last :meth:`choose` (None: no row had the mean)
        self.averaged: FloatArray | None = None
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
    def serving(self) -> str:
        """The model serving now, in words."""
        if self.chosen == AVERAGE:
            return (f"the mean of the papers' model and the {len(self.candidates)} candidates "
                    f'by their evidence (largest weight {self.weights.max():.2f})')
        return "the papers' model" if self.chosen < 0 else tissue_name(
            self.candidates[self.chosen])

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
            if self.chosen == AVERAGE:
                self.weights = model_weights(self.papers_squares, self.squares, self.samples,
                                             self._rank)[:, 0]
        chosen = self.chosen
        if chosen == AVERAGE:
            mean = float(mean_friction(self.weights[:, None], output.friction_force,
                                       frictions)[0])
            if not math.isfinite(mean):
                return output
            return output._replace(friction_force=mean,
                                   cutting_force=output.interaction_force - mean)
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
        """The evidence's choice (-1: the papers'; AVERAGE: too few samples): the class's rule.

        ``current``: the one serving.
        """
        if self.samples < self._friction.still_tissue_samples:
            return AVERAGE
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

        -1: the papers', i: candidate i, :data:`AVERAGE` the mean (its weights per row in
        :attr:`averaged`). The runs differ only in the friction (and so the tip force); the
        state carries on to the next call.
        """
        rows = self._accumulate(papers, candidates)
        n = papers.cutting_force.shape[0]
        if rows is None:
            self.averaged = np.repeat(self.weights[:, None], n, axis=1) \
                if self.chosen == AVERAGE else None
            return np.full(n, self.chosen, dtype=np.int64)
        scored, samples, papers_squares, squares, behind = rows
        evidence = self._decisions(scored, samples, papers_squares, squares)
        backed = self.backed | (np.cumsum(behind | (samples > 0)) > 0)
        chosen = np.where(backed, evidence, 0)
        # (before the first scored sample of this call the carried choice stands)
        chosen[:int(np.argmax(scored))] = self.chosen
        average = chosen == AVERAGE
        self.averaged = None
        if average.any():
            self.averaged = np.full((self.weights.size, n), np.nan)
            self.averaged[:, average] = model_weights(
                papers_squares[average], squares[:, average], samples[average], self._rank)
            if chosen[-1] == AVERAGE:
                self.weights = self.averaged[:, -1].copy()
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
                current = AVERAGE
            elif not (current >= 0 and squares[current, i] < limit[i]
                      and not best_ranked[i] < switch[current, i]):
                current = int(best[i]) if best_ok[i] else -1
            out[i] = current
        # unscored rows carry the choice before them
        last = np.maximum.accumulate(np.where(scored, index, -1))
        return np.where(last >= 0, out[np.maximum(last, 0)], self.evidence)
