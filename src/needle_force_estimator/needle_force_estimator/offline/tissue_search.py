"""The zero-lag tissue bank's likelihood of each tissue hypothesis over a whole recording.

:func:`.whole_bag.search_tissue` asks which tissue hypothesis the recording's summed
log-likelihood favours (docs/models.md, "The tissue bank"). Every hypothesis sees the same
velocity, contact and interaction force as the papers' model (only its friction differs), so
:class:`HypothesisScorer` takes them once from the papers' run and advances the hypotheses'
friction alone, all in one compiled call (:class:`~..core.tissue_bank.FrictionBank`), on every
``stride``-th joint sample; the friction at the wrench stamps is interpolated as the cutting
stage reads it (:func:`~..core.cutting_batch.estimates_at`). :func:`refine_state` then looks
between the grid's tissue states.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from needle_common.arrays import FloatArray

from ..core import cutting_batch
from ..core.cutting_batch import CuttingSeries
from ..core.cutting_config import CuttingConfig
from ..core.estimate_buffer import FRICTION
from ..core.friction_config import FrictionConfig
from ..core.observer import ObserverRun
from ..core.tissue_bank import FrictionBank, TissueBank

__all__ = ['REFINE_RUNS', 'REFINE_TOLERANCE', 'HypothesisScorer', 'nelder_mead', 'refine_state']

#: The refinement's budget: thinned runs of the whole recording the optimiser may make, and the
#: relative change of the tissue state (in log k_t and log tau) at which it stops.
REFINE_RUNS = 24
REFINE_TOLERANCE = 0.02


class HypothesisScorer:
    """Each hypothesis's log-likelihood over the recording, beside the papers' model's.

    Args:
        friction: The bank's friction parameters (``tissue_memory``, floor, margins).
        cutting: Cutting parameters (the estimate buffer's limits, ``track_tolerance``).
        stamps: The friction samples' stamps [s] (the papers' run's valid ones).
        velocity: Their velocities (the papers' run's, zero-lag).
        contact: Their contact lengths [m] (the papers' run's).
        rotation: Their rotation joint positions [rad] (NaN: none).
        wrench_stamps: The wrench stamps [s].
        papers: The papers' model's cutting outputs at them.

    """

    def __init__(self, friction: FrictionConfig, cutting: CuttingConfig, stamps: FloatArray,
                 velocity: ObserverRun, contact: FloatArray, rotation: FloatArray,
                 wrench_stamps: FloatArray, papers: CuttingSeries) -> None:
        """Keep the inputs every hypothesis shares."""
        self.friction, self.cutting = friction, cutting
        self._inputs = (stamps, velocity, np.where(np.isfinite(contact), contact, 0.0),
                        rotation)
        self.wrench_stamps, self.papers = wrench_stamps, papers
        self._where: dict[int, FloatArray] = {}
        #: the papers' model's score (log prior + evidence) in the last bank scored
        self.papers_score = np.nan

    def _positions(self, stride: int) -> FloatArray:
        """Per wrench sample, the (fractional) index of the friction sample it reads."""
        if stride not in self._where:
            stamps, velocity = self._inputs[0][::stride], self._inputs[1]
            index = np.arange(stamps.size, dtype=np.float64)
            zeros = np.zeros(stamps.size)
            at = cutting_batch.estimates_at(self.cutting, self.wrench_stamps,
                                            cutting_batch.EstimateSeries(
                                                stamps, velocity.position[::stride], zeros,
                                                zeros, zeros, index, zeros))
            self._where[stride] = at.values[:, FRICTION]
        return self._where[stride]

    def frictions(self, candidates: Sequence[FrictionConfig], stride: int) -> FloatArray:
        """Each candidate's friction [N] at the wrench stamps (candidates x wrench samples)."""
        stamps, velocity, contact, rotation = (x[::stride] for x in (
            self._inputs[0], self._inputs[1].velocity_slow
            if candidates[0].source == 'slow' else self._inputs[1].velocity_fast,
            self._inputs[2], self._inputs[3]))
        forces, _, _ = FrictionBank(candidates).process(
            np.ascontiguousarray(stamps), np.ascontiguousarray(velocity),
            np.ascontiguousarray(contact), np.ascontiguousarray(
                self._inputs[1].position[::stride]), np.ascontiguousarray(rotation))
        where = self._positions(stride)
        ok = np.isfinite(where)
        low = np.clip(np.floor(np.where(ok, where, 0.0)).astype(np.int64), 0,
                      max(forces.shape[1] - 2, 0))
        high = np.minimum(low + 1, forces.shape[1] - 1)
        share = np.where(ok, where, 0.0) - low
        at = forces[:, low] + share * (forces[:, high] - forces[:, low])
        return np.where(ok[None, :], at, np.nan)

    def scores(self, candidates: Sequence[FrictionConfig], log_priors: npt.ArrayLike,
               stride: int) -> tuple[FloatArray, list[TissueBank]]:
        """Each candidate's log prior plus evidence, each in a bank beside the papers' model."""
        forces = self.frictions(candidates, stride)
        priors = np.asarray(log_priors, dtype=float)
        scores = np.empty(len(candidates))
        banks = []
        for k, candidate in enumerate(candidates):
            bank = TissueBank(self.friction, self.cutting, [candidate])
            evidence = bank.log_likelihood(self.wrench_stamps, self.papers,
                                           [self.papers._replace(friction_force=forces[k])])
            self.papers_score = float(bank.log_prior[0] + evidence[0])
            scores[k] = priors[k] + evidence[1]
            banks.append(bank)
        return scores, banks


def nelder_mead(function: Callable[[FloatArray], float], simplex: FloatArray,
                evaluations: int, xatol: float, fatol: float) -> FloatArray:
    """The minimum by the Nelder-Mead simplex (reflect 1, expand 2, contract and shrink 1/2).

    From ``simplex`` (rows: its vertices), ``evaluations`` calls (a last shrink finishes its
    vertices: up to the dimension more), until the vertices
    lie within ``xatol`` and their values within ``fatol`` of the best (scipy's stopping rule;
    its import alone costs a fresh process ~0.4 s). Returns the best vertex.
    """
    points = [np.asarray(p, dtype=float) for p in simplex]
    values = [function(p) for p in points]
    used = len(points)
    while used < evaluations:
        order = np.argsort(values, kind='stable')
        points, values = [points[i] for i in order], [values[i] for i in order]
        if max(float(np.max(np.abs(p - points[0]))) for p in points[1:]) <= xatol \
                and max(abs(v - values[0]) for v in values[1:]) <= fatol:
            break
        centre = np.mean(points[:-1], axis=0)
        reflected = 2.0 * centre - points[-1]
        at_reflected = function(reflected)
        used += 1
        if at_reflected < values[0]:
            expanded = 3.0 * centre - 2.0 * points[-1]
            at_expanded = function(expanded)
            used += 1
            points[-1], values[-1] = (expanded, at_expanded) if at_expanded < at_reflected \
                else (reflected, at_reflected)
        elif at_reflected < values[-2]:
            points[-1], values[-1] = reflected, at_reflected
        else:
            outside = at_reflected < values[-1]
            contracted = centre + (0.5 if outside else -0.5) * (centre - points[-1])
            at_contracted = function(contracted)
            used += 1
            if at_contracted < (at_reflected if outside else values[-1]):
                points[-1], values[-1] = contracted, at_contracted
            else:  # shrink toward the best
                for i in range(1, len(points)):
                    points[i] = points[0] + 0.5 * (points[i] - points[0])
                    values[i] = function(points[i])
                used += len(points) - 1
    return points[int(np.argmin(values))]


def refine_state(scorer: HypothesisScorer, start: FrictionConfig, log_prior_of_state: float,
                 stride: int) -> tuple[float, FrictionConfig, TissueBank] | None:
    """The tissue state between the grid points: the likelihood maximised from ``start``.

    Over ``log k_t`` and ``log tau`` (``tau = c_t / k_t``, the engagement kept;
    :func:`nelder_mead`, about :data:`REFINE_RUNS` runs on every ``stride``-th joint sample, as
    the grid's first round), scored by the summed log-likelihood as the grid was (the prior is
    the grid point's: a state is a state); the most likely state is then scored at the full
    rate, as the grid's verified points. Returns its score, the state and its bank; None when
    nothing ran or the grid point stays the most likely.
    """
    scores: dict[tuple[float, float], float] = {}

    def state(x: npt.NDArray[np.float64]) -> FrictionConfig:
        stiffness = float(np.exp(np.clip(x[0], np.log(10.0), np.log(1e6))))
        tau = float(np.exp(np.clip(x[1], np.log(1e-3), np.log(30.0))))
        return replace(start, tissue_stiffness=stiffness, tissue_damping=stiffness * tau)

    def negative(x: npt.NDArray[np.float64]) -> float:
        config = state(x)
        key = (config.tissue_stiffness, config.tissue_damping)
        if key not in scores:
            scores[key] = float(scorer.scores([config], [log_prior_of_state], stride)[0][0])
        return -scores[key]

    x0 = np.log([start.tissue_stiffness, start.tissue_damping / start.tissue_stiffness])
    # (the grid is a factor 3 apart: the first simplex spans half of it)
    simplex = np.array([x0, x0 + [0.55, 0.0], x0 + [0.0, 0.55]])
    nelder_mead(negative, simplex, REFINE_RUNS, REFINE_TOLERANCE, 1e-3)
    if not scores:
        return None
    stiffness, damping = max(scores, key=lambda k: scores[k])
    if (stiffness, damping) == (start.tissue_stiffness, start.tissue_damping):
        return None  # (the grid point itself: verified already)
    refined = replace(start, tissue_stiffness=stiffness, tissue_damping=damping)
    full, banks = scorer.scores([refined], [log_prior_of_state], 1)
    return float(full[0]), refined, banks[0]
