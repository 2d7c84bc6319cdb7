"""The tissue nobody identified, estimated: a Bayesian bank of tissue hypotheses (no rclpy).

With the tissue not known (:attr:`~.friction_config.FrictionConfig.chooses_tissue`) the
friction runs several models of the tissue side by side on the same encoder samples: the
papers' estimator (hypothesis 0), the rigid tissue's and Kelvin-Voigt tissue states
(:func:`~.friction_config.tissue_candidates`). Each predicts a friction ``F_m`` and so a tip
force ``T_m = F_int - F_m`` at every wrench sample. :class:`TissueBank` weighs them by the
likelihood of those tip forces (``docs/models.md``, "The tissue bank"):

* where the tip is free (:func:`tip_free_depth`) ``T`` is noise: a Gaussian term
  ``-T_m^2 / (2 s^2) - log s``;
* elsewhere in contact ``T`` is only bounded: ``log Phi(T_m / s)`` (a tip does not pull) and,
  while the needle backs out of its deepest point, also ``log Phi((T_ref - T_m) / s)`` (its
  load does not rise above the one at the deepest point), ``Phi`` the standard normal CDF;
* ``s^2 = noise^2 + floor^2``: the noise of the interaction force learnt from the data
  (:class:`WrenchNoise`) and ``model_error_floor`` [N].

The evidence recursion is ``e_m <- exp(-dt / tissue_memory) e_m + l_m`` over the wrench
samples, the weights the softmax of ``log prior_m + e_m`` (a constant prior: a third each to
the papers' model, the rigid tissue and the tissue states, shared equally among those). The
friction served is the posterior mean ``sum w_m F_m``, its variance ``sum w_m (F_m - F)^2 +
floor^2``; the tip force's adds the noise. :meth:`TissueBank.update` is one wrench sample
(live), :meth:`TissueBank.run` a piece of a recording (the same recursion on arrays, continuing
the state, equal to rounding), :meth:`TissueBank.log_likelihood` the sum without forgetting
(offline, one model for the whole recording). With one hypothesis (a known tissue) the bank
gives the uncertainty only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.special import log_ndtr

from needle_common.arrays import FloatArray

from .cutting_batch import CuttingSeries
from .cutting_config import CuttingConfig, CuttingOutput
from .friction_config import FrictionConfig, tissue_candidates, tissue_name

__all__ = ['BankRun', 'TissueBank', 'TissueEstimate', 'WrenchNoise', 'hypothesis_name',
           'in_contact', 'log_prior', 'tip_free_depth']

#: Largest exponent the piecewise closed form of the decaying sums lets grow within a block
#: (exp(600) ~ 1e260, inside float64's range).
_BLOCK_EXPONENT = 600.0
#: The mean absolute second difference of white noise of deviation sigma is
#: sqrt(6) * sigma * sqrt(2 / pi): the noise estimate's conversion.
_ABS_D2_PER_SIGMA = math.sqrt(6.0) * math.sqrt(2.0 / math.pi)


def hypothesis_name(friction: FrictionConfig | None) -> str:
    """A hypothesis in words (None: the papers' estimator), with what declares it."""
    return "the papers' model" if friction is None else tissue_name(friction)


def log_prior(candidates: Sequence[FrictionConfig]) -> FloatArray:
    """The hypotheses' constant log prior: the papers' first, then ``candidates``.

    Even odds between the three kinds of tissue model (the papers' velocity-driven one, the
    rigid tissue, a Kelvin-Voigt tissue state), a kind's share split equally among its
    hypotheses (normalised over the kinds present).
    """
    kinds = ['papers'] + ['state' if c.has_tissue_state else 'rigid' for c in candidates]
    present = set(kinds)
    counts = {k: kinds.count(k) for k in present}
    return np.array([-math.log(len(present) * counts[k]) for k in kinds])


def in_contact(valid: npt.ArrayLike, stale: npt.ArrayLike,
               frictions: FloatArray) -> npt.NDArray[np.bool_]:
    """Fresh wrench samples with the shaft in contact: any model's friction not 0.

    ``frictions``: hypotheses x samples (out of contact every model's is exactly 0).
    """
    touching = (np.asarray(frictions) != 0.0).any(axis=0)
    return np.asarray(valid, dtype=bool) & ~np.asarray(stale, dtype=bool) & touching


def tip_free_depth(tip_depth: npt.ArrayLike, max_depth: npt.ArrayLike,
                   friction: FrictionConfig, cutting: CuttingConfig) -> npt.NDArray[np.bool_]:
    """The tip free by its depth: ``tip_free_margin`` behind the deepest point, or through."""
    depth = np.asarray(tip_depth)
    through = (depth > friction.tissue_thickness + cutting.track_tolerance) \
        if friction.tissue_thickness > 0.0 else np.zeros(depth.shape, dtype=bool)
    return np.asarray((depth < np.asarray(max_depth) - friction.tip_free_margin) | through)


def _decayed_sums(stamps: FloatArray, terms: FloatArray, start: FloatArray, last_stamp: float,
                  memory: float) -> FloatArray:
    """``y_k = exp(-(t_k - t_{k-1}) / memory) * y_{k-1} + terms_k``, from ``y = start``.

    ``terms``: rows x samples; ``start`` (rows) is the state at ``last_stamp`` (NaN: the first
    sample carries no decay). ``memory`` 0: plain sums. The closed form
    ``y_k = L_k (y_0 + sum_{j<=k} terms_j / L_j)``, ``L_k = exp(-(t_k - t_0) / memory)``, in
    blocks short enough for ``1 / L`` to stay finite.
    """
    rows, n = terms.shape
    out = np.empty((rows, n))
    if n == 0:
        return out
    if memory <= 0.0:
        return np.cumsum(terms, axis=1) + start[:, None]
    origin = stamps[0] if not math.isfinite(last_stamp) else last_stamp
    carry = start.copy()
    first = 0
    while first < n:
        limit = origin + _BLOCK_EXPONENT * memory
        last = max(int(np.searchsorted(stamps, limit, side='right')), first + 1)
        block = slice(first, last)
        exponent = (stamps[block] - origin) / memory
        decay = np.exp(-exponent)
        out[:, block] = decay * (carry[:, None] + np.cumsum(terms[:, block] * np.exp(exponent),
                                                            axis=1))
        carry = out[:, last - 1].copy()
        origin = float(stamps[last - 1])
        first = last
    return out


class WrenchNoise:
    """The interaction force's noise [N], learnt causally from its second differences.

    ``sigma = mean|F_k - 2 F_(k-1) + F_(k-2)| / (sqrt(6) sqrt(2 / pi))`` (exact for white
    noise), the mean exponentially weighted over ``memory`` seconds (0: all samples equally
    weighted) and robust to the rare steps of a puncture (an absolute, not a square). Slow
    changes of the force (the friction, a hold) leave the second difference near 0.

    Args:
        memory: Averaging time [s] (the tissue bank's ``tissue_memory``).

    """

    def __init__(self, memory: float) -> None:
        """No sample yet: the noise is not known (:attr:`sigma` 0)."""
        self.memory = memory
        self._previous = (math.nan, math.nan)  # F_(k-1), F_(k-2)
        self._mean = 0.0  # the weighted mean of |second difference|
        self._weight = 0.0  # the weights' sum (decayed), for an unbiased start
        self._stamp = math.nan

    @property
    def sigma(self) -> float:
        """The noise so far [N] (0 before the third finite sample)."""
        return self._mean / self._weight / _ABS_D2_PER_SIGMA if self._weight > 0.0 else 0.0

    def run(self, stamps: FloatArray, force: FloatArray) -> FloatArray:
        """The noise after each sample (non-finite forces skipped), continuing the state."""
        stamps = np.asarray(stamps, dtype=float)
        force = np.asarray(force, dtype=float)
        finite = np.isfinite(force)
        values = np.concatenate(([self._previous[1], self._previous[0]], force[finite]))
        d2 = np.abs(values[2:] - 2.0 * values[1:-1] + values[:-2])
        counted = np.isfinite(d2)
        at = stamps[finite]
        terms = np.vstack((np.where(counted, d2, 0.0), counted.astype(float)))
        sums = _decayed_sums(at, terms, np.array([self._mean, self._weight]), self._stamp,
                             self.memory)
        sigma = np.zeros(force.size)
        if at.size:
            with np.errstate(invalid='ignore', divide='ignore'):
                per = np.where(sums[1] > 0.0, sums[0] / sums[1] / _ABS_D2_PER_SIGMA, 0.0)
            sigma[finite] = per
            # a non-finite sample holds the noise before it
            index = np.maximum.accumulate(np.where(finite, np.arange(force.size), -1))
            held = np.where(index >= 0, sigma[np.maximum(index, 0)], self.sigma)
            sigma = held
            self._mean, self._weight = float(sums[0, -1]), float(sums[1, -1])
            self._stamp = float(at[-1])
            tail = values[-2:]
            self._previous = (float(tail[-1]), float(tail[-2]))
        else:
            sigma[:] = self.sigma
        return sigma


class TissueEstimate(NamedTuple):
    """The live tissue estimate: the leading hypothesis and how sure the bank is of it.

    Attributes:
        hypothesis: The leading hypothesis in words (:func:`hypothesis_name`).
        stiffness: Its tissue stiffness k_t [N/m] (inf: rigid tissue; NaN: the papers'
            velocity-driven model, which has none).
        damping: Its tissue damping c_t [N s/m] (as ``stiffness``).
        engagement: Its ``tissue_engagement`` ('rigid', 'papers' for those two).
        weight: Its posterior weight [-].
        effective_samples: The evidence's samples, decayed by the memory [-].
        noise: The learnt noise of the interaction force [N].
        hypotheses: How many hypotheses the bank holds.

    """

    hypothesis: str
    stiffness: float
    damping: float
    engagement: str
    weight: float
    effective_samples: float
    noise: float
    hypotheses: int


class BankRun(NamedTuple):
    """The bank over a piece of a recording: per wrench sample.

    Attributes:
        weights: Posterior weights, hypotheses x samples.
        friction: The posterior mean friction [N] (the papers' where a hypothesis has none).
        friction_std: Its 1-sigma [N].
        cutting_std: The tip force's 1-sigma [N].

    """

    weights: FloatArray
    friction: FloatArray
    friction_std: FloatArray
    cutting_std: FloatArray


class TissueBank:
    """The bank of tissue hypotheses and their Bayesian weights (module docstring).

    Args:
        friction: Friction parameters (``tissue_memory``, ``model_error_floor``,
            ``tip_free_margin``, ``tissue_thickness``, ``tissue_search``).
        cutting: Cutting parameters (``track_tolerance``).
        candidates: The hypotheses beside the papers' model (None: the live ones when no
            tissue state is known, else none: the bank then gives the uncertainty only).

    """

    def __init__(self, friction: FrictionConfig, cutting: CuttingConfig,
                 candidates: Sequence[FrictionConfig] | None = None) -> None:
        """Start with the prior and no evidence."""
        self.friction = friction
        #: the cutting parameters it reads (``track_tolerance``)
        self.cutting = cutting
        if candidates is None:
            candidates = tissue_candidates(friction, live=True) if friction.chooses_tissue \
                else []
        #: the hypotheses beside the papers' model (hypothesis i + 1)
        self.candidates = list(candidates)
        self.log_prior = log_prior(self.candidates)
        count = self.log_prior.size
        #: each hypothesis's decayed log-likelihood so far
        self.evidence = np.zeros(count)
        #: the posterior weights after the last sample
        self.weights = self._normalise(self.evidence)
        #: the evidence's samples, decayed
        self.effective_samples = 0.0
        #: samples scored, and of them the tip-free ones
        self.samples = 0
        self.free_samples = 0
        #: the sum of squared tip forces over the tip-free samples, per hypothesis [N^2]
        self.free_squares = np.zeros(count)
        #: the same decayed, the decayed count of the tip-free samples, the decayed sum of
        #: each hypothesis's censored terms, and its learnt error variance [N^2]
        self.free_sum = np.zeros(count)
        self.free_count = 0.0
        self.censored = np.zeros(count)
        self._variance = np.full(count, friction.model_error_floor ** 2)
        self._clock = 0.0  # the evidence's clock [s]: time with the tip free
        self.noise = WrenchNoise(friction.tissue_memory)
        #: each hypothesis's tip force at the last sample at the deepest point (NaN: none)
        self.references = np.full(count, math.nan)
        self._stamp = math.nan

    @property
    def size(self) -> int:
        """The number of hypotheses (the papers' model included)."""
        return int(self.log_prior.size)

    def _normalise(self, evidence: FloatArray) -> FloatArray:
        log_w = self.log_prior[:, None] + evidence.reshape(self.log_prior.size, -1)
        w = np.exp(log_w - log_w.max(axis=0))
        return np.asarray(w / w.sum(axis=0)).reshape(evidence.shape)

    def update(self, stamp: float, output: CuttingOutput, estimate_stale: bool,
               frictions: npt.ArrayLike) -> CuttingOutput:
        """One wrench sample: take its output (with the papers' friction); return the mean's.

        Args:
            stamp: The wrench stamp [s].
            output: The cutting estimator's output at it, made with the papers' friction.
            estimate_stale: Whether its estimate was stale.
            frictions: Each candidate's friction at that stamp [N] (NaN: none).

        """
        fields = output._asdict()
        fields['estimate_stale'] = estimate_stale
        column = CuttingSeries(**{k: np.array([v]) for k, v in fields.items()},
                               status=np.zeros(1, np.uint8), valid=np.ones(1, dtype=bool))
        forces = np.asarray(frictions, dtype=float).reshape(-1, 1)
        run = self._run(np.array([stamp]), column, forces)
        if not math.isfinite(run.friction[0]):
            return output._replace(friction_force_std=float(run.friction_std[0]),
                                   cutting_force_std=float(run.cutting_std[0]))
        return output._replace(friction_force=float(run.friction[0]),
                               cutting_force=output.interaction_force - float(run.friction[0]),
                               friction_force_std=float(run.friction_std[0]),
                               cutting_force_std=float(run.cutting_std[0]))

    def run(self, stamps: npt.ArrayLike, papers: CuttingSeries,
            candidates: Sequence[CuttingSeries]) -> BankRun:
        """The bank over a piece of a recording (the runs differ only in the friction).

        ``stamps``: the wrench stamps [s]; ``papers``: the cutting outputs with the papers'
        friction; ``candidates``: with each candidate's. The state carries on to the next call.
        """
        forces = np.array([c.friction_force for c in candidates]).reshape(
            len(candidates), papers.friction_force.shape[0])
        return self._run(np.asarray(stamps, dtype=float), papers, forces)

    def merge(self, papers: CuttingSeries, run: BankRun) -> CuttingSeries:
        """``papers`` with the posterior mean's friction and tip force, and their 1-sigma."""
        ok = np.isfinite(run.friction)
        friction = np.where(ok, run.friction, papers.friction_force)
        return papers._replace(friction_force=friction, cutting_force=np.where(
            ok, papers.interaction_force - friction, papers.cutting_force),
            friction_force_std=run.friction_std, cutting_force_std=run.cutting_std)

    def _scored(self, papers: CuttingSeries, forces: FloatArray
                ) -> tuple[FloatArray, npt.NDArray[np.bool_], FloatArray]:
        """All hypotheses' frictions, the samples scored, and their tip forces."""
        all_forces = np.vstack((np.asarray(papers.friction_force, dtype=float)[None, :],
                                forces))
        residuals = np.asarray(papers.interaction_force, dtype=float)[None, :] - all_forces
        with np.errstate(invalid='ignore'):
            scored = in_contact(papers.valid, papers.estimate_stale, all_forces) \
                & np.isfinite(residuals).all(axis=0)
        return all_forces, scored, residuals

    def _classes(self, papers: CuttingSeries, scored: npt.NDArray[np.bool_],
                 residuals: FloatArray) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_],
                                                 npt.NDArray[np.bool_], FloatArray]:
        """Free, bounded and backing-out samples, and each one's reference tip force."""
        n = scored.size
        with np.errstate(invalid='ignore'):
            free = scored & tip_free_depth(papers.tip_depth, papers.max_depth, self.friction,
                                           self.cutting)
            bounded = scored & ~free
            backing = bounded & (papers.tip_depth
                                 < papers.max_depth - self.cutting.track_tolerance)
            deepest = bounded & (papers.tip_depth >= papers.max_depth)
        # the reference a sample sees: the tip force at the last deepest sample before it
        index = np.arange(n)
        last_deepest = np.maximum.accumulate(np.where(deepest, index, -1))
        before = np.concatenate(([-1], last_deepest[:-1]))
        reference = np.where(before >= 0, residuals[:, np.maximum(before, 0)],
                             self.references[:, None])
        if deepest.any():
            self.references = residuals[:, int(last_deepest[-1])].copy()
        return free, bounded, backing & np.isfinite(reference).all(axis=0), reference

    def _evidence(self, stamps: FloatArray, papers: CuttingSeries, scored: npt.NDArray[np.bool_],
                  residuals: FloatArray, noise: FloatArray, memory: float
                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Each hypothesis's log evidence and learnt error variance after each sample.

        Returns:
            The log evidence (hypotheses x samples), the error variance [N^2] (the same), the
            decayed count of the samples scored.

        """
        free, bounded, bound, reference = self._classes(papers, scored, residuals)
        # the evidence's clock runs while the tip is free: the samples that tell the models
        # apart fully replace the old ones; while the tip force is only bounded (cutting, a
        # hold at the front) nothing is forgotten
        steps = np.diff(np.concatenate(([self._stamp if math.isfinite(self._stamp)
                                         else (stamps[0] if stamps.size else 0.0)], stamps)))
        clock = self._clock + np.cumsum(np.where(free, steps, 0.0))
        last_clock = self._clock if math.isfinite(self._stamp) else math.nan
        floor = self.friction.model_error_floor
        prior_samples = self.friction.error_prior_samples
        a0 = 0.5 * prior_samples
        b0 = a0 * (floor * floor + noise * noise)  # the prior's scale: noise and floor
        squares = np.where(free, residuals, 0.0) ** 2
        rows = self.size
        sums = _decayed_sums(clock, np.vstack((squares, free[None, :].astype(float),
                                               scored[None, :].astype(float))),
                             np.concatenate((self.free_sum, [self.free_count,
                                                             self.effective_samples])),
                             last_clock, memory)
        free_sum, free_count, counted = sums[:rows], sums[rows], sums[rows + 1]
        shape = a0 + 0.5 * free_count
        rate = b0 + 0.5 * free_sum
        variance = rate / shape  # the error variance each hypothesis has learnt
        if not stamps.size:
            return variance, variance, counted
        # the censored terms take one scale for all: the best-fitting hypothesis's learnt
        # error before the sample (causal); a scale of each hypothesis's own would let a model
        # that fits badly where the tip is free shrug off the bounds it breaks elsewhere
        previous = self._variance if math.isfinite(self._stamp) else np.full(rows, b0[0] / a0)
        before = np.concatenate((previous[:, None], variance[:, :-1]), axis=1)
        scale = np.broadcast_to(np.sqrt(before.min(axis=0)), residuals.shape)
        safe = np.where(scored, residuals, 0.0) / scale
        terms = np.zeros_like(residuals)
        terms[:, bounded] = log_ndtr(safe[:, bounded])
        terms[:, bound] += log_ndtr((np.maximum(reference[:, bound], 0.0)
                                     - residuals[:, bound]) / scale[:, bound])
        censored = _decayed_sums(clock, terms, self.censored, last_clock, memory)
        # the free samples' marginal likelihood under the inverse-gamma prior (Student-t):
        # -(a0 + n/2) log(b0 + S/2), up to what all hypotheses share
        evidence = censored - shape * np.log(rate)
        self.samples += int(np.count_nonzero(scored))
        self.free_samples += int(np.count_nonzero(free))
        self.free_squares += squares.sum(axis=1)
        if stamps.size:
            self.free_sum, self.free_count = free_sum[:, -1].copy(), float(free_count[-1])
            self.censored = censored[:, -1].copy()
            self._variance = variance[:, -1].copy()
            self._clock = float(clock[-1])
        return evidence, variance, counted

    def _run(self, stamps: FloatArray, papers: CuttingSeries, forces: FloatArray) -> BankRun:
        all_forces, scored, residuals = self._scored(papers, forces)
        noise = self.noise.run(stamps, np.where(papers.valid, papers.interaction_force,
                                                np.nan))
        evidence, variance, counted = self._evidence(stamps, papers, scored, residuals, noise,
                                                     self.friction.tissue_memory)
        weights = self._normalise(evidence) if stamps.size else np.empty((self.size, 0))
        if stamps.size:
            self.evidence = evidence[:, -1].copy()
            self.effective_samples = float(counted[-1])
            self.weights = weights[:, -1].copy()
            self._stamp = float(stamps[-1])
        finite = np.isfinite(all_forces).all(axis=0)
        safe = np.where(finite, all_forces, 0.0)
        mean = np.where(finite, (weights * safe).sum(axis=0), np.nan)
        spread = (weights * (safe - np.where(finite, mean, 0.0)) ** 2).sum(axis=0)
        touching = (safe != 0.0).any(axis=0)
        floor = self.friction.model_error_floor
        # the tip force's error where it is free is the friction's and the noise: the
        # friction's own is what the learnt variance holds beyond the noise (not below the floor)
        learnt = (weights * variance).sum(axis=0)
        friction_var = np.where(touching, spread + np.maximum(learnt - noise * noise,
                                                              floor * floor), 0.0)
        return BankRun(weights, mean, np.sqrt(friction_var),
                       np.sqrt(friction_var + noise * noise))

    def log_likelihood(self, stamps: npt.ArrayLike, papers: CuttingSeries,
                       candidates: Sequence[CuttingSeries]) -> FloatArray:
        """Each hypothesis's log evidence over a piece, no forgetting (the state carries on).

        (The noise learnt over the piece as it goes.)
        """
        forces = np.array([c.friction_force for c in candidates]).reshape(
            len(candidates), papers.friction_force.shape[0])
        _, scored, residuals = self._scored(papers, forces)
        stamps = np.asarray(stamps, dtype=float)
        noise = self.noise.run(stamps, np.where(papers.valid, papers.interaction_force,
                                                np.nan))
        evidence, _, counted = self._evidence(stamps, papers, scored, residuals, noise, 0.0)
        if stamps.size:
            self.evidence = evidence[:, -1].copy()
            self.effective_samples = float(counted[-1])
            self._stamp = float(stamps[-1])
        self.weights = self._normalise(self.evidence)
        return self.evidence

    @property
    def leading(self) -> int:
        """The hypothesis with the largest weight (0: the papers')."""
        return int(np.argmax(self.weights))

    def config_of(self, hypothesis: int) -> FrictionConfig | None:
        """A hypothesis's friction parameters (None: the papers' model)."""
        return None if hypothesis == 0 else self.candidates[hypothesis - 1]

    def estimate(self) -> TissueEstimate:
        """The live tissue estimate (:class:`TissueEstimate`)."""
        lead = self.leading
        config = self.config_of(lead)
        if config is None:
            stiffness, damping, engagement = math.nan, math.nan, 'papers'
        elif not config.has_tissue_state:
            stiffness, damping, engagement = math.inf, math.inf, 'rigid'
        else:
            stiffness, damping = config.tissue_stiffness, config.tissue_damping
            engagement = config.tissue_engagement
        return TissueEstimate(hypothesis_name(config), stiffness, damping, engagement,
                              float(self.weights[lead]), self.effective_samples,
                              self.noise.sigma, self.size)

    def summary(self) -> str:
        """The evidence in a line: the leading hypothesis, its weight, the samples, errors."""
        lead = self.leading
        return (f'leading {hypothesis_name(self.config_of(lead))} at weight '
                f'{self.weights[lead]:.2f} of {self.size} hypotheses; {self.evidence_line()}')

    def evidence_line(self) -> str:
        """The samples and each model's error where it is known (the tip free), in words."""
        lead = self.leading
        n = max(self.free_samples, 1)
        return (f'{self.samples} wrench samples in contact, {self.free_samples} with the tip '
                f'free, where the tip force is all friction error: its RMS '
                f"{1e3 * math.sqrt(self.free_squares[0] / n):.1f} mN with the papers' model, "
                f'{1e3 * math.sqrt(self.free_squares[lead] / n):.1f} mN with the leading one; '
                f'wrench noise {1e3 * self.noise.sigma:.1f} mN')
