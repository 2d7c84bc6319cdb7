"""The defaults' tissue choice: the papers' friction model or the rigid tissue's, from the data.

With no tissue state known the estimator runs the rigid tissue's model until the needle first
backs out, then the papers' model, and takes the rigid tissue's where its tip force shows it
fits better: its residuals where the tip is free, its excess over what a tip can do where the
tip is behind the deepest point. Scored against the
simulator's truth on reference bags the suite ships, with the physical friction values only: a
slab that does not move (``identification_rigid``), a firm porcine tissue that the needle drags
0.4 mm (``insert_porcine_firm``), and liver and porcine tissue that it drags millimetres
(``insert_12mm_s``, ``insert_porcine_tissue``).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from needle_force_estimator.core.cutting_batch import CuttingSeries
from needle_force_estimator.core.cutting_config import CuttingConfig, CuttingOutput, Phase
from needle_force_estimator.core.friction_config import FrictionConfig
from needle_force_estimator.core.tissue_choice import (
    AVERAGE,
    TissueChoice,
    in_contact,
    mean_friction,
    model_weights,
    tip_bound_excess,
    tip_free,
)
from needle_force_estimator.offline import whole_bag as offline
from needle_force_estimator.offline.whole_bag import friction_choice, merge_choice

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / 'benchmarks'))
import accuracy  # noqa: E402

CUTTING = CuttingConfig()


def _runs(seed: int, n: int, papers_rms: float, still_rms: float
          ) -> tuple[CuttingSeries, CuttingSeries]:
    """Wrench samples of a run with each model, about half tip-free, a quarter behind the
    deepest point (bounded), residuals of these sizes."""
    rng = np.random.default_rng(seed)
    interaction = rng.normal(0.3, 0.1, n)
    in_contact = rng.random(n) < 0.9
    papers_friction = np.where(in_contact, interaction - rng.normal(0.0, papers_rms, n), 0.0)
    still_friction = np.where(in_contact, interaction - rng.normal(0.0, still_rms, n), 0.0)
    valid = rng.random(n) < 0.95
    depth = rng.choice([0.03, 0.055, 0.06], n, p=[0.5, 0.25, 0.25])

    def run(friction: np.ndarray) -> CuttingSeries:
        zeros = np.zeros(n)
        return CuttingSeries(interaction - friction, interaction, zeros, friction,
                             np.full(n, Phase.SLIDING, dtype=np.uint8), depth, np.full(n, 0.06),
                             zeros.astype(bool), zeros.astype(np.uint32), zeros,
                             rng.random(n) < 0.02, zeros.astype(np.uint8), valid)
    papers = run(papers_friction)
    return papers, run(still_friction)._replace(estimate_stale=papers.estimate_stale)


def _two(friction: FrictionConfig) -> TissueChoice:
    """The choice between the papers' model and the rigid tissue's alone."""
    return TissueChoice(friction, CUTTING, [friction.still_tissue()])


def _per_sample(choice: TissueChoice, papers: CuttingSeries,
                candidates: list[CuttingSeries]) -> np.ndarray:
    """The choice per sample (:meth:`TissueChoice.update`); what it served checked against
    :func:`merge_choice` of the choice over arrays (the mean's weights to rounding)."""
    chosen = []
    served = np.full((2, papers.valid.size), np.nan)
    for i in range(papers.valid.size):
        if papers.valid[i]:  # the live stage only sees produced outputs
            output = CuttingOutput(*(column[i].item() for column in papers[:11]))
            out = choice.update(output, bool(papers.estimate_stale[i]),
                                [float(c.friction_force[i]) for c in candidates])
            served[:, i] = out.friction_force, out.cutting_force
            if choice.chosen == -1:
                assert out is output
        chosen.append(choice.chosen)
    arrays = TissueChoice(choice._friction, CUTTING, choice.candidates)
    merged = merge_choice(papers, candidates, arrays.choose(papers, candidates), arrays.averaged)
    valid = papers.valid
    np.testing.assert_allclose(served[:, valid], np.array(
        [merged.friction_force[valid], merged.cutting_force[valid]]), rtol=1e-12, atol=1e-15)
    return np.array(chosen)


def test_the_mean_weighs_each_model_by_its_evidence() -> None:
    # S**(-n/2), normalised; the rank scales the candidates' sums; even before any sample
    rank = np.array([0.9, 1.0])
    np.testing.assert_allclose(model_weights(1.0, [1.0, 4.0], 0, rank)[:, 0], [1 / 3] * 3)
    expected = np.array([1.0, 0.9 ** -1, 4.0 ** -1])
    np.testing.assert_allclose(model_weights(1.0, [1.0, 4.0], 2, rank)[:, 0],
                               expected / expected.sum())
    # per column; a zero sum takes it all (shared among the zeros), a large n as good as
    w = model_weights([1.0, 0.0], [[2.0, 0.0], [3.0, 5.0]], [400, 3], rank)
    np.testing.assert_allclose(w[:, 0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(w[:, 1], [0.5, 0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(mean_friction(w, [1.0, 2.0], [[3.0, 4.0], [5.0, 6.0]]),
                               [1.0, 3.0])


@pytest.mark.parametrize(('papers_rms', 'still_rms', 'expect'),
                         [(0.2, 0.02, True), (0.02, 0.2, False), (0.05, 0.045, False)])
def test_the_choice_per_sample_is_the_choice_over_arrays(papers_rms: float, still_rms: float,
                                                          expect: bool) -> None:
    friction = FrictionConfig()
    papers, still = _runs(3, 2000, papers_rms, still_rms)
    chosen = (two := _two(friction)).choose(papers, [still])
    np.testing.assert_array_equal(_per_sample(_two(friction), papers, [still]), chosen)
    assert chosen[-1] == (0 if expect else -1)  # a tenth of the residual: taken; else not
    # in pieces, the state carried on: the same choice
    choice = _two(friction)
    parts = [choice.choose(CuttingSeries(*(c[a:a + 317] for c in papers)),
                           [CuttingSeries(*(c[a:a + 317] for c in still))])
             for a in range(0, 2000, 317)]
    np.testing.assert_array_equal(np.concatenate(parts), chosen)
    assert (chosen == AVERAGE).sum() > 0  # after backing out, before the samples are in
    merged = merge_choice(papers, [still], chosen, two.averaged)
    kept = chosen != AVERAGE  # (the mean's rows: test_the_choice_among_candidates_...)
    np.testing.assert_array_equal(merged.friction_force[kept],
                                  np.where(chosen == 0, still.friction_force,
                                           papers.friction_force)[kept])
    with pytest.raises(ValueError, match='no weights'):  # the mean's rows need its weights
        merge_choice(papers, [still], chosen)
    # still_tissue_samples 0: no choice at all (the papers' estimator throughout)
    assert not FrictionConfig(still_tissue_samples=0).chooses_tissue
    assert FrictionConfig().chooses_tissue and not FrictionConfig(
        tissue_damping=0.0).chooses_tissue


def test_the_choice_among_candidates_takes_the_best() -> None:
    # three candidates (the first the rigid tissue's, weighted by the parsimony): the one
    # with the smallest residuals serves, per sample and over arrays alike, in pieces too
    friction = FrictionConfig()
    runs = [_runs(6, 3000, 0.2, rms) for rms in (0.1, 0.02, 0.05)]
    papers = runs[0][0]
    candidates = [still for _, still in runs]
    configs = [friction.still_tissue(), *(dataclasses.replace(
        friction, tissue_stiffness=k, tissue_damping=k) for k in (300.0, 3000.0))]
    chosen = (whole := TissueChoice(friction, CUTTING, configs)).choose(papers, candidates)
    assert chosen[-1] == 1 and set(np.unique(chosen)) <= {AVERAGE, -1, 0, 1, 2}
    np.testing.assert_array_equal(
        _per_sample(TissueChoice(friction, CUTTING, configs), papers, candidates), chosen)
    choice = TissueChoice(friction, CUTTING, configs)
    parts = [choice.choose(CuttingSeries(*(c[a:a + 401] for c in papers)),
                           [CuttingSeries(*(c[a:a + 401] for c in run)) for run in candidates])
             for a in range(0, 3000, 401)]
    np.testing.assert_array_equal(np.concatenate(parts), chosen)
    assert 'tissue_stiffness: 300,' in choice.summary()
    merged = merge_choice(papers, candidates, chosen, whole.averaged)
    kept = chosen != AVERAGE
    np.testing.assert_array_equal(merged.cutting_force[kept], np.select(
        [chosen == i for i in range(3)], [c.cutting_force for c in candidates],
        papers.cutting_force)[kept])
    # while the samples are too few, the models' mean weighted by S**(-n/2)
    chosen = (fresh := TissueChoice(friction, CUTTING, configs)).choose(papers, candidates)
    window = np.flatnonzero(chosen == AVERAGE)
    assert window.size and fresh.averaged is not None
    np.testing.assert_allclose(fresh.averaged[:, window].sum(axis=0), 1.0)
    averaged = merge_choice(papers, candidates, chosen, fresh.averaged)
    forces = np.array([papers.friction_force, *(c.friction_force for c in candidates)])
    np.testing.assert_allclose(averaged.friction_force[window], np.sum(
        fresh.averaged[:, window] * forces[:, window], axis=0))
    np.testing.assert_allclose(averaged.cutting_force[window], averaged.interaction_force[window]
                               - averaged.friction_force[window])
    # the live default: the rigid tissue's and 12 tissue states, a decade apart
    live = TissueChoice(friction, CUTTING).candidates
    assert len(live) == 13 and live[0].tissue_damping == 0.0
    assert sorted({c.tissue_stiffness for c in live[1:]}) == [300.0, 3000.0, 30000.0]
    assert len(TissueChoice(dataclasses.replace(friction, tissue_search='rigid'),
                            CUTTING).candidates) == 1


def test_the_choice_waits_for_its_samples_and_leaves_a_worse_model() -> None:
    friction = FrictionConfig(still_tissue_samples=100)
    first = _runs(4, 600, 0.2, 0.02)   # the rigid model fits ...
    then = _runs(5, 4000, 0.02, 0.2)   # ... then it does not (the tissue began to move)
    papers, still = (CuttingSeries(*(np.concatenate(c) for c in zip(a, b, strict=True)))
                     for a, b in zip(first, then, strict=True))
    chosen = _two(friction).choose(papers, [still])
    free = tip_free(papers.valid, papers.estimate_stale, papers.tip_depth, papers.max_depth,
                    papers.friction_force, still.friction_force, friction, CUTTING)
    behind = in_contact(papers.valid, papers.estimate_stale, papers.friction_force,
                        still.friction_force) & ~free & (
        papers.tip_depth < papers.max_depth - CUTTING.track_tolerance)
    # the rigid model serves until the first sample in contact behind the deepest point, ...
    backed = int(np.argmax(in_contact(papers.valid & still.valid, papers.estimate_stale,
                                      papers.friction_force, still.friction_force)
                           & (papers.tip_depth < papers.max_depth - friction.backing_margin)))
    assert (chosen[:backed] == 0).all() and chosen[backed] == AVERAGE
    # ... then the models' mean until the evidence takes it again: at the 100th sample counted
    taken = backed + int(np.argmax(chosen[backed:] >= 0))
    assert np.cumsum(free | behind)[taken] == 100
    # and left once its squares are no longer below still_tissue_ratio of the papers'
    assert chosen[599] == 0 and chosen[-1] == -1
    np.testing.assert_array_equal(_per_sample(_two(friction), papers, [still]), chosen)


def test_the_tip_is_free_behind_its_margin_or_through_the_far_face() -> None:
    friction = FrictionConfig(tissue_thickness=0.076, tip_free_margin=0.01)
    depth = np.array([0.05, 0.0405, 0.0395, 0.08, 0.03, 0.03, 0.03])
    free = tip_free([True] * 7, [False] * 5 + [True, False], depth, [0.05] * 7,
                    [0.1] * 6 + [0.0], [0.1] * 6 + [0.0], friction, CUTTING)
    # at the deepest point, within the margin: not; 10.5 mm behind: free; through the far
    # face: free; stale or out of contact (both frictions 0): not
    np.testing.assert_array_equal(free, [False, False, True, True, True, False, False])
    # each friction sample follows the choice at the last wrench sample stamped before it
    np.testing.assert_array_equal(
        friction_choice(np.array([1.0, 2.0, 3.0]), np.array([-1, 3, -1]),
                        np.array([0.5, 1.0, 1.5, 2.5, 3.5]), before=(2, None))[0],
        [2, 2, -1, 3, -1])
    # and, where the mean serves, the weights of that wrench sample (before: the carried)
    weights = np.array([[np.nan, 0.2], [np.nan, 0.8]])
    at, rows = friction_choice(np.array([1.0, 2.0]), np.array([0, AVERAGE]),
                               np.array([0.5, 1.5, 2.5]), weights,
                               before=(AVERAGE, np.array([0.6, 0.4])))
    np.testing.assert_array_equal(at, [AVERAGE, 0, AVERAGE])
    assert rows is not None
    np.testing.assert_array_equal(rows[:, [0, 2]], [[0.6, 0.2], [0.4, 0.8]])


def test_the_tip_force_bounds() -> None:
    # never negative; behind the deepest point not above its value there (a negative one
    # counts as 0; none yet: no upper bound); at or ahead of it no upper bound
    tip = np.array([-0.2, 0.5, 0.5, 0.5, 0.05, 0.2])
    backing = np.array([True, True, False, True, True, True])
    reference = np.array([0.3, 0.3, 0.3, np.nan, -0.1, 0.3])
    np.testing.assert_allclose(tip_bound_excess(tip, backing, reference),
                               [-0.2, 0.2, 0.0, 0.0, 0.05, 0.0], atol=1e-15)
    # the per-sample choice: the reference is the tip force at the last deepest sample
    friction = FrictionConfig(still_tissue_samples=1)
    choice = _two(friction)

    def sample(depth: float, interaction: float, papers: float, still: float) -> None:
        choice.update(CuttingOutput(interaction - papers, interaction, 0.0, papers,
                                    Phase.SLIDING, depth, 0.06, False, 0, 0.0, False),
                      False, [still])
    sample(0.06, 1.0, 0.7, 0.7)     # at the deepest point: both tip forces 0.3
    sample(0.0599, 0.2, -0.5, -0.5)  # backing out: tip 0.7, 0.4 above 0.3, for both
    assert choice.samples == 1 and choice.papers_squares == pytest.approx(0.16)
    sample(0.059, 0.0, 0.8, -0.5)    # the papers' turns late: -0.8; the rigid's 0.5
    assert choice.papers_squares == pytest.approx(0.16 + 0.64)
    assert choice.squares[0] == pytest.approx(0.16 + 0.04) and choice.chosen == 0


def _rmse(name: str, configs: offline.Configs, *, zero_lag: bool) -> float:
    bag = accuracy.read_bag(ROOT / 'bags' / name)
    est = offline.estimate(configs, bag['t_joint'], bag['q_joint'], bag['t_wrench'],
                           bag['force_z'], zero_lag=zero_lag)
    return accuracy.score(bag, est)['friction']


def _papers_after_the_reversal(name: str, configs: offline.Configs) -> float:
    """Causal on a tissue that moves, the rigid tissue's the only candidate (``tissue_search:
    rigid``): the rigid tissue's model until the needle first backs out, the two models' mean
    until ``still_tissue_samples`` are counted, the papers' from there to the end (the
    evidence never takes the rigid one). Returns the papers' friction RMSE [mN], causal."""
    configs = configs._replace(friction=dataclasses.replace(configs.friction,
                                                            tissue_search='rigid'))
    bag = accuracy.read_bag(ROOT / 'bags' / name)
    args = (bag['t_joint'], bag['q_joint'], bag['t_wrench'], bag['force_z'])
    chosen = offline.estimate(configs, *args, zero_lag=False).cutting
    papers_configs, candidates = offline.choice_configs(configs)
    papers, rigid = (offline.estimate(c, *args, zero_lag=False).cutting
                     for c in (papers_configs, candidates[0]))
    backed = int(np.argmax(in_contact(papers.valid & rigid.valid, papers.estimate_stale,
                                      papers.friction_force, rigid.friction_force)
                           & (papers.tip_depth
                              < papers.max_depth - configs.friction.backing_margin)))
    assert 0 < backed and rigid.friction_force[:backed].any()
    np.testing.assert_array_equal(chosen.friction_force[:backed], rigid.friction_force[:backed])
    choice = TissueChoice(configs.friction, configs.cutting, candidates=[candidates[0].friction])
    window = choice.choose(papers, [rigid]) == AVERAGE
    decided = backed + int(np.argmax(~window[backed:]))
    assert window[backed] and not window[decided:].any()
    low, high = (np.minimum(papers.friction_force, rigid.friction_force),
                 np.maximum(papers.friction_force, rigid.friction_force))
    assert (low[window] - 1e-12 <= chosen.friction_force[window]).all()
    assert (chosen.friction_force[window] <= high[window] + 1e-12).all()
    np.testing.assert_array_equal(chosen.friction_force[decided:],
                                  papers.friction_force[decided:])
    return accuracy.rms(np.where(papers.valid, papers.friction_force - bag['friction_force'],
                                 np.nan))


def test_the_rigid_model_serves_until_the_needle_first_backs_out() -> None:
    # advancing at the deepest point, then a hold whose position noise stays within the
    # margin: the rigid tissue's (no evidence yet); from the first sample the margin behind:
    # the models' mean (no sample counted to choose by); advancing again later does not bring
    # the rigid one back without evidence
    friction = FrictionConfig()
    margin = friction.backing_margin
    depth = np.concatenate((np.linspace(0.01, 0.05, 50), 0.05 - 0.4 * margin * (
        np.arange(50) % 2), [0.05 - 2.0 * margin], np.linspace(0.0499, 0.06, 20)))
    n = depth.size
    max_depth = np.maximum.accumulate(depth)
    zeros = np.zeros(n)

    def run(friction_force: float) -> CuttingSeries:
        return CuttingSeries(0.5 - np.full(n, friction_force), np.full(n, 0.5), zeros,
                             np.full(n, friction_force), np.full(n, Phase.CUTTING, np.uint8),
                             depth, max_depth, zeros.astype(bool), zeros.astype(np.uint32),
                             zeros, zeros.astype(bool), zeros.astype(np.uint8),
                             np.ones(n, dtype=bool))
    papers, still = run(0.4), run(0.3)
    chosen = _two(friction).choose(papers, [still])
    np.testing.assert_array_equal(chosen, np.where(np.arange(n) < 100, 0, AVERAGE))
    np.testing.assert_array_equal(_per_sample(_two(friction), papers, [still]), chosen)


@pytest.mark.parametrize('zero_lag', [True, False])
def test_physical_values_alone_give_the_rigid_slab_the_suites_estimator(zero_lag: bool) -> None:
    # the defaults + 002's case-1 values on a slab that does not move: within 1.3x of the floor
    # (18.7 mN: the same model on the truth relative velocity), where the papers' estimator
    # on the same values gives 224 mN; offline (zero-lag) 19.8, live (causal) 22.8 mN measured
    configs = offline.load_configs(ROOT / 'bags' / 'physical_case1.yaml')
    assert configs.friction.chooses_tissue
    chosen = _rmse('identification_rigid', configs, zero_lag=zero_lag)
    papers = _rmse('identification_rigid', configs._replace(friction=dataclasses.replace(
        configs.friction, still_tissue_samples=0)), zero_lag=zero_lag)
    assert chosen < 1.3 * 18.7 and papers > 5.0 * chosen, (chosen, papers)


def test_physical_values_alone_find_the_liver_moving() -> None:
    # the liver moves with the needle: live (causal) the rigid model's excess at the reversal
    # is 20x the papers', so with the rigid tissue's alone the choice keeps the papers'
    # estimator from the reversal on (bit for bit); with the live grid a tissue state takes
    # over there (28.4 mN against the papers' 41.5, measured); offline (zero-lag) the search
    # finds a tissue state that fits it: 24.4 mN (floor 21.9), measured
    configs = offline.load_configs([ROOT / 'src' / 'needle_force_estimator' / 'config' / f
                                    for f in ('paper_porcine_liver.yaml',)])
    physical = dataclasses.replace(
        FrictionConfig(), **{k: getattr(configs.friction, k) for k in (
            'model', 'sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha', 'shape_exponent',
            'ramp_width', 'reference_length', 'contact_mode', 'contact_length',
            'entry_position', 'tissue_thickness')})
    configs = configs._replace(friction=physical, observer=type(configs.observer)())
    assert physical.chooses_tissue
    papers = configs._replace(friction=dataclasses.replace(physical, still_tissue_samples=0))
    papers_rmse = _papers_after_the_reversal('insert_12mm_s', configs)
    assert _rmse('insert_12mm_s', configs, zero_lag=False) < 0.8 * papers_rmse
    found = _rmse('insert_12mm_s', configs, zero_lag=True)
    assert found < 1.25 * 21.9 and found < 0.7 * _rmse('insert_12mm_s', papers, zero_lag=True)


def test_physical_values_alone_find_the_firm_tissue() -> None:
    # porcine tissue 20x firmer than the preset's (the needle drags it 0.4 mm): on the steady
    # retraction both models fit alike (tip-free ratio 1.02); at the reversal the papers'
    # friction turns late and the rigid tissue's overshoots; the models' mean serves until the
    # evidence chooses, then the suite's models: live within 2.5x of the floor (15.5 mN; 28.2
    # measured, the papers' 118.1); offline the search finds the tissue state: 18.7 mN
    configs = offline.load_configs(ROOT / 'bags' / 'physical_porcine_tissue.yaml')
    assert configs.friction.chooses_tissue
    assert _rmse('insert_porcine_firm', configs, zero_lag=False) < 2.5 * 15.5
    assert _rmse('insert_porcine_firm', configs, zero_lag=True) < 1.25 * 15.5
    # on the preset's tissue (dragged 8 mm) the rigid tissue's turns early and leaves a tip
    # force that rises as the needle backs out: with the rigid tissue's alone, live the
    # papers' estimator once the evidence is in, bit for bit; with the live grid a tissue
    # state: 64.7 mN against 127.0, measured (the search offline: 81.2)
    papers_rmse = _papers_after_the_reversal('insert_porcine_tissue', configs)
    assert _rmse('insert_porcine_tissue', configs, zero_lag=False) < 0.7 * papers_rmse


def test_no_rigid_estimate_at_a_stamp_keeps_the_papers_output() -> None:
    # the rigid tissue's estimate missing at a stamp (NaN): the output is the papers', never NaN
    choice = _two(FrictionConfig())
    output = CuttingOutput(0.1, 0.5, 0.0, 0.4, Phase.SLIDING, 0.05, 0.05, False, 0, 0.0, False)
    assert choice.update(output, False, [float('nan')]) is output
    assert choice.samples == 0  # and it is no evidence
    chosen = choice.update(output, False, [0.45])  # (at the deepest point: the rigid's)
    assert (chosen.friction_force, chosen.cutting_force) == (0.45, 0.5 - 0.45)
