"""The tissue nobody identified, estimated: a Bayesian bank of tissue hypotheses (no rclpy).

With the tissue not known (:attr:`~.friction_config.FrictionConfig.chooses_tissue`) the
friction runs several models of the tissue side by side on the same encoder samples: the
papers' estimator (hypothesis 0), the rigid tissue's and Kelvin-Voigt tissue states
(:func:`~.friction_config.tissue_candidates`). Each predicts a friction ``F_m`` and so a tip
force ``T_m = F_int - F_m`` at every wrench sample. :class:`TissueBank` weighs them by the
likelihood of those tip forces (``docs/models.md``, "The tissue bank"):

* where the tip is free (``tip_free_margin`` behind the deepest point, or through the tissue)
  ``T`` is noise: a Gaussian term ``-T_m^2 / (2 s^2) - log s``;
* elsewhere in contact ``T`` is only bounded: ``log Phi(T_m / s)`` (a tip does not pull) and,
  while the needle backs out of its deepest point, also ``log Phi((T_ref - T_m) / s)`` (its
  load does not rise above the one at the deepest point), ``Phi`` the standard normal CDF;
* each hypothesis learns its error variance (an inverse-gamma prior on noise^2 + floor^2, the
  noise learnt from the data, :class:`WrenchNoise`), so the free samples' evidence is
  Student-t; the censored terms take the best hypothesis's learnt scale.

The evidence decays by ``exp(-dt / tissue_memory)`` on the clock of the tip-free samples; the
weights are the softmax of ``log prior_m + e_m`` (a constant prior: a third each to the papers'
model, the rigid tissue and the tissue states, shared equally among those). The friction served
is the posterior mean ``sum w_m F_m``, its variance ``sum w_m (F_m - F)^2`` plus the learnt
error beyond the noise (not below the floor); the tip force's adds the noise. One compiled
recursion (:data:`~.cutting_kernel.BANK_KERNEL`) serves every form: :meth:`TissueBank.update`
is a piece of one wrench sample (live), :meth:`TissueBank.run` a piece of a recording (the state
carried on), :meth:`TissueBank.log_likelihood` a piece without forgetting (offline, one model
for the whole recording). With one hypothesis (a known tissue) the bank gives the uncertainty
only. :class:`FrictionBank` advances the hypotheses' friction, all in one compiled call.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from needle_common.arrays import BoolArray, FloatArray
from needle_common.params import ConfigError

from .cutting_batch import CuttingSeries
from .cutting_config import CuttingConfig, CuttingOutput
from .cutting_kernel import (
    _B_EFFECTIVE,
    _B_FREE,
    _B_SAMPLES,
    _H_CENSORED,
    _H_REFERENCE,
    _H_SQUARES,
    BANK_KERNEL,
    N_BANK_HYPOTHESIS,
    N_BANK_STATE,
)
from .friction import FrictionModel, count_runs
from .friction_config import DEADBAND_SLOT, FrictionConfig, tissue_candidates, tissue_name
from .friction_kernels import BANK_DISPLACEMENT, REJECTED

__all__ = ['BankRun', 'FrictionBank', 'TissueBank', 'TissueEstimate', 'WrenchNoise',
           'hypothesis_name', 'log_prior']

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


class FrictionBank:
    """Displacement-driven models (the tissue bank's hypotheses) advanced on the same samples.

    One compiled call advances them all (:data:`~.friction_kernels.BANK_DISPLACEMENT`), each
    exactly as its :class:`FrictionModel` would (the same kernel, from rest); they learn one
    encoder count. ``update`` is a sample, ``process`` a piece; the state carries on.

    Raises:
        ConfigError: A model that is not displacement-driven.

    """

    def __init__(self, configs: Sequence[FrictionConfig]) -> None:
        """The models at rest (z = 0), waiting for their first sample."""
        models = [FrictionModel(c) for c in configs]
        if not all(m._displacement for m in models):
            raise ConfigError('a friction bank holds displacement-driven models only')
        self.configs = list(configs)
        self._params = np.array([[*m._args, *m._tissue_args, m.config.needle_radius]
                                 for m in models], dtype=np.float64).reshape(len(models), 19)
        self._radius = self._params[:, -1].copy()
        self._count = models[0]._count if models else None
        self._states = np.zeros((len(models), 10))
        self._states[:, 8] = math.nan  # no rotation seen
        self._sample = [np.empty(1) for _ in range(5)]  # a sample's inputs, reused

    @property
    def size(self) -> int:
        """The number of models."""
        return len(self.configs)

    def process(self, stamps: FloatArray, velocity: FloatArray, lengths: FloatArray,
                positions: FloatArray, rotations: FloatArray
                ) -> tuple[FloatArray, FloatArray, BoolArray]:
        """Forces [N] and friction torques [N m] (models x samples), and the samples taken."""
        n = stamps.shape[0]
        out = np.empty((self.size, n, 6))
        flags = np.empty((self.size, n), dtype=np.int8)
        for a, b, deadband in count_runs(self._count, positions, self._params[0, DEADBAND_SLOT]):
            self._params[:, DEADBAND_SLOT] = deadband
            whole = b - a == n
            piece = out if whole else np.empty((self.size, b - a, 6))
            piece_flags = flags if whole else np.empty((self.size, b - a), dtype=np.int8)
            BANK_DISPLACEMENT(stamps[a:b], velocity[a:b], positions[a:b], lengths[a:b],
                              rotations[a:b], self._states, self._params, piece, piece_flags)
            if not whole:
                out[:, a:b], flags[:, a:b] = piece, piece_flags
        return out[:, :, 0], self._radius[:, None] * out[:, :, 4], flags[0] != REJECTED

    def update(self, stamp: float, velocity: float, length: float, position: float,
               rotation: float) -> tuple[FloatArray, FloatArray] | None:
        """One sample: each model's force [N] and friction torque [N m]; None if refused."""
        inputs = self._sample
        for array, value in zip(inputs, (stamp, velocity, position, length, rotation),
                                strict=True):
            array[0] = value
        stamps, velocities, positions, lengths, rotations = inputs
        forces, torques, taken = self.process(stamps, velocities, lengths, positions, rotations)
        return (forces[:, 0], torques[:, 0]) if taken[0] else None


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
        self.noise = WrenchNoise(friction.tissue_memory)
        # the recursion's state (cutting_kernel._bank_kernel): the bank's, and per hypothesis
        # the decayed sum of squared free tip forces, of its censored terms, its learnt error
        # variance [N^2], its tip force at the last deepest sample (NaN: none), the squares' sum
        self._state = np.zeros(N_BANK_STATE)
        self._hypotheses = np.zeros((count, N_BANK_HYPOTHESIS))
        self._hypotheses[:, _H_REFERENCE] = math.nan
        self._one = (np.empty((1, 7)), np.empty((count, 1)))  # a live sample's inputs

    @property
    def size(self) -> int:
        """The number of hypotheses (the papers' model included)."""
        return int(self.log_prior.size)

    @property
    def effective_samples(self) -> float:
        """The evidence's samples, decayed by the memory."""
        return float(self._state[_B_EFFECTIVE])

    @property
    def samples(self) -> int:
        """Samples scored so far."""
        return int(self._state[_B_SAMPLES])

    @property
    def free_samples(self) -> int:
        """Of them, the ones with the tip free."""
        return int(self._state[_B_FREE])

    @property
    def free_squares(self) -> FloatArray:
        """Per hypothesis, the sum of squared tip forces over the tip-free samples [N^2]."""
        return self._hypotheses[:, _H_SQUARES].copy()

    @property
    def censored(self) -> FloatArray:
        """Per hypothesis, the decayed sum of its censored terms."""
        return self._hypotheses[:, _H_CENSORED].copy()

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
        samples, forces = self._one
        samples[0, :6] = (stamp, output.interaction_force, output.tip_depth, output.max_depth,
                          1.0, 1.0 if estimate_stale else 0.0)
        samples[0, 6] = self.noise.run(samples[0, :1], samples[0, 1:2])[0]
        forces[0, 0] = output.friction_force
        forces[1:, 0] = frictions
        run = self._piece(samples, forces, self.friction.tissue_memory)
        friction, friction_std, cutting_std = (float(x) for x in run[2][0])
        if not math.isfinite(friction):
            return output._replace(friction_force_std=friction_std,
                                   cutting_force_std=cutting_std)
        return output._replace(friction_force=friction,
                               cutting_force=output.interaction_force - friction,
                               friction_force_std=friction_std, cutting_force_std=cutting_std)

    def run(self, stamps: npt.ArrayLike, papers: CuttingSeries,
            candidates: Sequence[CuttingSeries]) -> BankRun:
        """The bank over a piece of a recording (the runs differ only in the friction).

        ``stamps``: the wrench stamps [s]; ``papers``: the cutting outputs with the papers'
        friction; ``candidates``: with each candidate's. The state carries on to the next call.
        """
        samples, forces = self._columns(stamps, papers, candidates)
        weights, _, out = self._piece(samples, forces, self.friction.tissue_memory)
        return BankRun(weights, out[:, 0], out[:, 1], out[:, 2])

    def merge(self, papers: CuttingSeries, run: BankRun) -> CuttingSeries:
        """``papers`` with the posterior mean's friction and tip force, and their 1-sigma."""
        ok = np.isfinite(run.friction)
        friction = np.where(ok, run.friction, papers.friction_force)
        return papers._replace(friction_force=friction, cutting_force=np.where(
            ok, papers.interaction_force - friction, papers.cutting_force),
            friction_force_std=run.friction_std, cutting_force_std=run.cutting_std)

    def _columns(self, stamps: npt.ArrayLike, papers: CuttingSeries,
                 candidates: Sequence[CuttingSeries]) -> tuple[FloatArray, FloatArray]:
        """The kernel's inputs of a piece: its samples (n, 7) and every hypothesis's friction."""
        stamps = np.asarray(stamps, dtype=float)
        samples = np.empty((stamps.size, 7))
        samples[:, 0] = stamps
        samples[:, 1] = papers.interaction_force
        samples[:, 2] = papers.tip_depth
        samples[:, 3] = papers.max_depth
        samples[:, 4] = papers.valid
        samples[:, 5] = papers.estimate_stale
        samples[:, 6] = self.noise.run(stamps, np.where(papers.valid, papers.interaction_force,
                                                        np.nan))
        forces = np.array([papers.friction_force, *(c.friction_force for c in candidates)],
                          dtype=float).reshape(self.size, stamps.size)
        return samples, forces

    def _piece(self, samples: FloatArray, forces: FloatArray, memory: float
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The recursion over a piece (:data:`~.cutting_kernel.BANK_KERNEL`).

        Returns weights and log evidence (hypotheses x samples), and per sample the mean
        friction, its 1-sigma and the tip force's (n, 3).
        """
        n = samples.shape[0]
        weights, evidence, out = np.empty((self.size, n)), np.empty((self.size, n)), \
            np.empty((n, 3))
        friction, cutting = self.friction, self.cutting
        BANK_KERNEL(samples, forces, self.log_prior, np.array([
            memory, friction.model_error_floor, 0.5 * friction.error_prior_samples,
            friction.tip_free_margin, friction.tissue_thickness, cutting.track_tolerance]),
            self._state, self._hypotheses, evidence, weights, out)
        if n:
            self.evidence = evidence[:, -1].copy()
            self.weights = weights[:, -1].copy()
        return weights, evidence, out

    def log_likelihood(self, stamps: npt.ArrayLike, papers: CuttingSeries,
                       candidates: Sequence[CuttingSeries]) -> FloatArray:
        """Each hypothesis's log evidence over a piece, no forgetting (the state carries on).

        (The noise learnt over the piece as it goes.)
        """
        self._piece(*self._columns(stamps, papers, candidates), 0.0)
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
