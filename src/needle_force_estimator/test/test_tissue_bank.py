"""The tissue bank against closed forms: the Bayesian update, its censored terms, its forms."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import norm

from needle_force_estimator.core.cutting_batch import CuttingSeries
from needle_force_estimator.core.cutting_config import CuttingConfig, CuttingOutput
from needle_force_estimator.core.friction_config import FrictionConfig, tissue_candidates
from needle_force_estimator.core.tissue_bank import TissueBank, WrenchNoise, log_prior

FLOOR = 0.05  # N
RIGID = dataclasses.replace(FrictionConfig(), tissue='rigid')


def series(interaction, friction, *, depth, max_depth) -> CuttingSeries:
    """Cutting outputs of one model: in contact, fresh, at the given depths."""
    n = len(interaction)
    interaction = np.asarray(interaction, dtype=float)
    friction = np.asarray(friction, dtype=float)
    nan = np.full(n, np.nan)
    return CuttingSeries(
        cutting_force=interaction - friction, interaction_force=interaction,
        inertial_force=np.zeros(n), friction_force=friction, phase=np.zeros(n, np.uint8),
        tip_depth=np.broadcast_to(np.asarray(depth, dtype=float), (n,)).copy(),
        max_depth=np.broadcast_to(np.asarray(max_depth, dtype=float), (n,)).copy(),
        puncture_detected=np.zeros(n, bool), puncture_count=np.zeros(n, np.uint32),
        estimate_age=np.zeros(n), estimate_stale=np.zeros(n, bool),
        status=np.zeros(n, np.uint8), valid=np.ones(n, bool), friction_force_std=nan,
        cutting_force_std=nan)


def bank(memory: float = 0.0, candidates=(RIGID,), prior_samples=10.0) -> TissueBank:
    config = dataclasses.replace(FrictionConfig(), tissue_memory=memory,
                                 model_error_floor=FLOOR, error_prior_samples=prior_samples)
    return TissueBank(config, CuttingConfig(), list(candidates))


def _two_hypotheses(n=40):
    stamps = 0.005 * np.arange(1, n + 1)
    interaction = np.full(n, 0.30)  # constant: second differences 0, the noise learnt 0
    rng = np.random.default_rng(1)
    papers_f = 0.30 + rng.normal(0.0, 0.04, n)
    rigid_f = 0.30 + rng.normal(0.0, 0.02, n)
    return stamps, interaction, papers_f, rigid_f


def test_each_hypothesis_learns_its_error_student_t_evidence():
    """Tip free: the inverse-gamma prior's marginal, -(a0 + n/2) log(b0 + S_m/2), a0 = nu/2,
    b0 = a0 * floor^2 (the noise 0), S_m the hypothesis's sum of squares."""
    stamps, interaction, papers_f, rigid_f = _two_hypotheses()
    free = dict(depth=0.0, max_depth=0.05)  # 50 mm behind the deepest point
    b = bank(prior_samples=6.0)
    run = b.run(stamps, series(interaction, papers_f, **free),
                [series(interaction, rigid_f, **free)])
    residuals = np.vstack((interaction - papers_f, interaction - rigid_f))
    a0, b0 = 3.0, 3.0 * FLOOR ** 2
    n = np.arange(1, stamps.size + 1)
    sums = np.cumsum(residuals ** 2, axis=1)
    log_w = log_prior([RIGID])[:, None] - (a0 + n / 2) * np.log(b0 + sums / 2)
    expected = np.exp(log_w - logsumexp(log_w, axis=0))
    np.testing.assert_allclose(run.weights, expected, rtol=1e-12, atol=1e-15)
    variance = (b0 + sums / 2) / (a0 + n / 2)
    forces = np.vstack((papers_f, rigid_f))
    mean = (expected * forces).sum(axis=0)
    spread = (expected * (forces - mean) ** 2).sum(axis=0)
    learnt = np.maximum((expected * variance).sum(axis=0), FLOOR ** 2)
    np.testing.assert_allclose(run.friction, mean, rtol=1e-12)
    np.testing.assert_allclose(run.friction_std, np.sqrt(spread + learnt), rtol=1e-12)
    assert b.free_samples == stamps.size


def test_two_gaussian_hypotheses_give_the_softmax_of_their_summed_log_likelihoods():
    """With the error known (a prior of very many samples: s = the floor, the noise 0) the
    Student-t evidence is the Gaussian one: the softmax of the summed log-likelihoods."""
    stamps, interaction, papers_f, rigid_f = _two_hypotheses()
    n = stamps.size
    free = dict(depth=0.0, max_depth=0.05)
    b = bank(prior_samples=2e6)
    run = b.run(stamps, series(interaction, papers_f, **free),
                [series(interaction, rigid_f, **free)])
    residuals = np.vstack((interaction - papers_f, interaction - rigid_f))
    terms = -residuals ** 2 / (2 * FLOOR ** 2) - math.log(FLOOR)
    log_w = log_prior([RIGID])[:, None] + np.cumsum(terms, axis=1)
    expected = np.exp(log_w - logsumexp(log_w, axis=0))
    # (the Gaussian limit to n / (2 a0) of the log-likelihoods, 1e-5 here)
    np.testing.assert_allclose(run.weights, expected, rtol=1e-3, atol=1e-12)
    mean = (expected * np.vstack((papers_f, rigid_f))).sum(axis=0)
    np.testing.assert_allclose(run.friction, mean, rtol=1e-5)
    assert b.free_samples == n


def test_the_censored_terms_are_the_normal_log_cdf():
    """At the deepest point (cutting) the tip force is only >= 0: log Phi(T / s); backing
    out it is also at most the one at the deepest point: log Phi((T_ref - T) / s)."""
    stamps = np.array([0.005, 0.010, 0.015])
    interaction = np.full(3, 0.5)
    papers_f = np.array([0.52, 0.47, 0.60])  # T: -0.02, 0.03, -0.10
    rigid_f = np.array([0.45, 0.40, 0.30])  # T: 0.05, 0.10, 0.20 (rises while backing out)
    depth = np.array([0.030, 0.030, 0.0299])  # at the deepest point, then 0.1 mm behind it
    b = bank()
    b.run(stamps, series(interaction, papers_f, depth=depth, max_depth=0.030),
          [series(interaction, rigid_f, depth=depth, max_depth=0.030)])
    tips = np.vstack((interaction - papers_f, interaction - rigid_f))
    expected = norm.logcdf(tips[:, 0] / FLOOR) + norm.logcdf(tips[:, 1] / FLOOR) \
        + norm.logcdf(tips[:, 2] / FLOOR) \
        + norm.logcdf((np.maximum(tips[:, 1], 0.0) - tips[:, 2]) / FLOOR)
    np.testing.assert_allclose(b.censored, expected, rtol=1e-12)
    # (no tip-free sample: the learnt error terms are the same for both)
    np.testing.assert_allclose(b.evidence - b.censored, (b.evidence - b.censored)[0])
    assert b.free_samples == 0 and b.samples == 3


def _recording(n=600, seed=4):
    rng = np.random.default_rng(seed)
    stamps = 0.005 * np.arange(1, n + 1) + rng.uniform(0, 1e-4, n)
    interaction = 0.3 + 0.1 * np.sin(stamps) + rng.normal(0.0, 0.005, n)
    papers_f = 0.3 + 0.1 * np.sin(stamps) + 0.03 * np.cos(3 * stamps)
    rigid_f = 0.3 + 0.1 * np.sin(stamps) + np.where(stamps < 1.5, 0.06, -0.005)
    depth = np.where(stamps < 1.0, 0.02, 0.0)  # at the front, then the tip free
    return stamps, interaction, papers_f, rigid_f, depth


def test_the_per_sample_and_the_batch_form_agree_to_rounding():
    stamps, interaction, papers_f, rigid_f, depth = _recording()
    whole = bank(memory=0.5)
    run = whole.run(stamps, series(interaction, papers_f, depth=depth, max_depth=0.02),
                    [series(interaction, rigid_f, depth=depth, max_depth=0.02)])
    one = bank(memory=0.5)
    for i in range(stamps.size):
        output = CuttingOutput(interaction[i] - papers_f[i], interaction[i], 0.0, papers_f[i],
                               0, depth[i], 0.02, False, 0, 0.0, False)
        got = one.update(stamps[i], output, False, [rigid_f[i]])
        assert got.friction_force == pytest.approx(run.friction[i], abs=1e-12)
        assert got.friction_force_std == pytest.approx(run.friction_std[i], abs=1e-12)
        assert got.cutting_force_std == pytest.approx(run.cutting_std[i], abs=1e-12)
        assert got.cutting_force == pytest.approx(interaction[i] - run.friction[i], abs=1e-12)
    np.testing.assert_allclose(one.evidence, whole.evidence, rtol=1e-9)
    assert one.effective_samples == pytest.approx(whole.effective_samples, rel=1e-12)


def test_the_posterior_follows_a_tissue_that_changes_within_its_memory():
    """The rigid tissue's model is right first, then the papers': with memory the weights
    turn within about a memory time; without, the early evidence holds them."""
    n = 800
    stamps = 0.005 * np.arange(1, n + 1)
    interaction = np.full(n, 0.4)
    papers_f = np.where(stamps < 3.0, 0.5, 0.4)
    rigid_f = np.where(stamps < 3.0, 0.4, 0.5)
    free = dict(depth=0.0, max_depth=0.05)
    for memory, after in ((0.2, 'papers'), (0.0, 'rigid')):
        run = bank(memory).run(stamps, series(interaction, papers_f, **free),
                               [series(interaction, rigid_f, **free)])
        assert run.weights[1, stamps < 3.0][-1] > 0.999
        late = run.weights[:, -1]
        assert (late[0] > 0.999) if after == 'papers' else (late[1] > 0.999)
        if memory > 0.0:  # turned within a memory time of the change
            turned = stamps[np.argmax(run.weights[0] > 0.5)]
            assert 3.0 < turned < 3.0 + memory


def test_the_wrench_noise_is_learnt_from_second_differences():
    rng = np.random.default_rng(7)
    stamps = 0.005 * np.arange(20000)
    force = 0.5 * np.sin(0.5 * stamps) + rng.normal(0.0, 0.012, stamps.size)
    force[5000] += 1.0  # a puncture's step does not blow it up
    sigma = WrenchNoise(0.0).run(stamps, force)
    assert sigma[-1] == pytest.approx(0.012, rel=0.05)
    noise = WrenchNoise(0.0)
    pieces = np.concatenate([noise.run(stamps[a:a + 777], force[a:a + 777])
                             for a in range(0, stamps.size, 777)])
    np.testing.assert_allclose(pieces, sigma, rtol=1e-9)


def test_the_prior_is_even_over_the_kinds_of_tissue_model():
    candidates = tissue_candidates(FrictionConfig(), live=True)
    prior = np.exp(log_prior(candidates))
    assert prior.sum() == pytest.approx(1.0)
    assert prior[0] == pytest.approx(1 / 3) and prior[1] == pytest.approx(1 / 3)
    assert prior[2:].sum() == pytest.approx(1 / 3)
    assert np.exp(log_prior([RIGID])).tolist() == pytest.approx([0.5, 0.5])


def test_a_known_tissue_gets_its_uncertainty_only():
    stamps, interaction, papers_f, _, depth = _recording(200)
    b = bank(candidates=())
    cut = series(interaction, papers_f, depth=depth, max_depth=0.02)
    merged = b.merge(cut, b.run(stamps, cut, []))
    np.testing.assert_array_equal(merged.friction_force, cut.friction_force)
    assert (merged.friction_force_std == FLOOR).all()
    assert (merged.cutting_force_std[2:] > FLOOR).all()  # (the noise from the third on)
    assert b.estimate().hypotheses == 1


def test_the_kernels_log_phi_is_scipys_in_both_tails():
    """The compiled recursion's own log Phi (numba has no scipy) against scipy's log_ndtr."""
    from scipy.special import log_ndtr as scipy_log_ndtr

    from needle_force_estimator.core.cutting_kernel import log_ndtr
    x = np.concatenate((np.linspace(-80.0, -36.0, 45), np.linspace(-36.0, 12.0, 481),
                        [-37.0, -1e-300, 0.0, 1e-300, 40.0]))
    got = np.array([log_ndtr(float(v)) for v in x])
    np.testing.assert_allclose(got, scipy_log_ndtr(x), rtol=1e-12, atol=0.0)


def test_the_refinements_simplex_finds_a_quadratics_minimum_and_keeps_its_budget():
    from needle_force_estimator.offline.tissue_search import nelder_mead
    calls = []

    def bowl(x):
        calls.append(x)
        return float((x[0] - 1.0) ** 2 + 4.0 * (x[1] + 2.0) ** 2 + 0.5 * x[0] * x[1])

    # the minimum of the quadratic in closed form: its gradient's zero
    expected = np.linalg.solve([[2.0, 0.5], [0.5, 8.0]], [2.0, -16.0])
    simplex = np.array([[0.0, 0.0], [0.55, 0.0], [0.0, 0.55]])
    found = nelder_mead(bowl, simplex, 400, 1e-9, 1e-12)
    np.testing.assert_allclose(found, expected, atol=1e-6)
    calls.clear()
    nelder_mead(bowl, simplex, 24, 1e-9, 1e-12)
    assert len(calls) <= 24 + 2  # (a last shrink may finish its vertices)
