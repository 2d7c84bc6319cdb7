"""The defaults' tissue choice: the papers' friction model or the rigid tissue's, from the data.

With no tissue state known the estimator starts with the papers' model and takes the rigid
tissue's where the tip-free residuals show it fits better. Scored against the simulator's truth
on two reference bags the suite ships: a slab that does not move (``identification_rigid``) and
liver that the needle drags (``insert_12mm_s``), with the physical friction values only.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from needle_force_estimator.core.cutting_config import CuttingConfig, CuttingOutput, Phase
from needle_force_estimator.core.estimate_buffer import Estimate, EstimateStatus
from needle_force_estimator.core.friction_config import FrictionConfig
from needle_force_estimator.core.pipeline import TissueChoice, choose_still, tip_free
from needle_force_estimator.offline import whole_bag as offline

ROOT = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(ROOT / 'benchmarks'))
import accuracy  # noqa: E402

CUTTING = CuttingConfig()


def _stream(seed: int, n: int, papers_rms: float, still_rms: float
            ) -> dict[str, np.ndarray]:
    """Wrench samples, about half of them tip-free, with residuals of the given sizes."""
    rng = np.random.default_rng(seed)
    interaction = rng.normal(0.3, 0.1, n)
    free_like = rng.random(n) < 0.5
    return {
        'valid': rng.random(n) < 0.95, 'stale': rng.random(n) < 0.02,
        'contact_length': np.where(rng.random(n) < 0.9, 0.05, 0.0),
        'velocity': np.where(rng.random(n) < 0.9, rng.choice([-1.0, 1.0], n) * 0.01, 0.0),
        'tip_depth': np.where(free_like, 0.03, 0.06), 'max_depth': np.full(n, 0.06),
        'interaction_force': interaction,
        'papers_cutting_force': rng.normal(0.0, papers_rms, n),
        'still_friction': interaction - rng.normal(0.0, still_rms, n),
    }


def _per_sample(friction: FrictionConfig, arrays: dict[str, np.ndarray]) -> np.ndarray:
    choice = TissueChoice(friction, CUTTING)
    still = []
    for i in range(arrays['valid'].size):
        if not arrays['valid'][i]:  # the live stage only sees produced outputs
            still.append(choice.still)
            continue
        papers = float(arrays['papers_cutting_force'][i])
        output = CuttingOutput(papers, float(arrays['interaction_force'][i]), 0.0,
                               float(arrays['interaction_force'][i]) - papers, Phase.SLIDING,
                               float(arrays['tip_depth'][i]), float(arrays['max_depth'][i]),
                               False, 0, 0.0, bool(arrays['stale'][i]))
        status = EstimateStatus.STALE if arrays['stale'][i] else EstimateStatus.OK
        estimate = Estimate(0.0, float(arrays['velocity'][i]), 0.0, 0.0, 0.0,
                            float(arrays['contact_length'][i]), 0.0, status)
        chosen = choice.update(output, estimate, float(arrays['still_friction'][i]))
        still.append(choice.still)
        if choice.still:  # the chosen output carries the rigid tissue's friction
            assert chosen.friction_force == arrays['still_friction'][i]
            assert chosen.cutting_force == output.interaction_force - chosen.friction_force
        else:
            assert chosen is output
    return np.array(still)


@pytest.mark.parametrize(('papers_rms', 'still_rms', 'expect'),
                         [(0.2, 0.02, True), (0.02, 0.2, False), (0.05, 0.045, False)])
def test_the_choice_per_sample_is_the_choice_over_arrays(papers_rms: float, still_rms: float,
                                                          expect: bool) -> None:
    friction = FrictionConfig()
    arrays = _stream(3, 2000, papers_rms, still_rms)
    batch = choose_still(friction, CUTTING, **arrays)
    np.testing.assert_array_equal(_per_sample(friction, arrays), batch)
    assert batch[-1] == expect  # a tenth of the residual: taken; ten times or alike: not
    # offline, non-causal: one choice for the whole recording, the one its evidence gives
    whole = choose_still(friction, CUTTING, causal=False, **arrays)
    assert whole.all() if expect else not whole.any()
    # never: still_tissue_samples 0 is a config that makes no choice at all
    assert not FrictionConfig(still_tissue_samples=0).chooses_tissue


def test_the_choice_waits_for_its_samples_and_leaves_a_worse_model() -> None:
    friction = FrictionConfig(still_tissue_samples=100)
    first = _stream(4, 600, 0.2, 0.02)   # the rigid model fits ...
    then = _stream(5, 4000, 0.02, 0.2)   # ... then it does not (the tissue began to move)
    arrays = {k: np.concatenate([first[k], then[k]]) for k in first}
    still = choose_still(friction, CUTTING, **arrays)
    free = tip_free(arrays['valid'], arrays['stale'], arrays['contact_length'],
                    arrays['velocity'], arrays['tip_depth'], arrays['max_depth'], friction,
                    CUTTING)
    taken = int(np.argmax(still))
    assert np.cumsum(free)[taken] == 100  # at the 100th tip-free sample, not before
    assert still[599] and not still[-1]  # and left once its squares exceed the papers'
    np.testing.assert_array_equal(_per_sample(friction, arrays), still)


def test_the_tip_is_free_behind_its_margin_or_through_the_far_face() -> None:
    friction = FrictionConfig(tissue_thickness=0.076, tip_free_margin=0.01)
    depth = np.array([0.05, 0.0505, 0.0395, 0.08, 0.03, 0.03, 0.03])
    free = tip_free([True] * 7, [False] * 5 + [True, False], [0.05] * 6 + [0.0],
                    [0.01] * 7, depth, [0.05] * 7, friction, CUTTING)
    # at the deepest point, within the margin: not; 10.5 mm behind: free; through the far
    # face: free; stale or out of contact: not
    np.testing.assert_array_equal(free, [False, False, True, True, True, False, False])


def _rmse(name: str, configs: offline.Configs, *, zero_lag: bool) -> float:
    bag = accuracy.read_bag(ROOT / 'bags' / name)
    est = offline.estimate(configs, bag['t_joint'], bag['q_joint'], bag['t_wrench'],
                           bag['force_z'], zero_lag=zero_lag)
    return accuracy.score(bag, est)['friction']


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


def test_physical_values_alone_keep_the_papers_estimator_on_dragged_liver() -> None:
    # the liver moves with the needle: the rigid model's residuals are 5x the papers' on the
    # retraction, so the choice keeps the papers' estimator (bit for bit)
    configs = offline.load_configs([ROOT / 'src' / 'needle_force_estimator' / 'config' / f
                                    for f in ('paper_porcine_liver.yaml',)])
    physical = dataclasses.replace(
        FrictionConfig(), **{k: getattr(configs.friction, k) for k in (
            'model', 'sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha', 'shape_exponent',
            'ramp_width', 'reference_length', 'contact_mode', 'contact_length',
            'entry_position', 'tissue_thickness')})
    configs = configs._replace(friction=physical, observer=type(configs.observer)())
    assert physical.chooses_tissue
    papers = dataclasses.replace(physical, still_tissue_samples=0)
    for zero_lag in (True, False):
        assert _rmse('insert_12mm_s', configs, zero_lag=zero_lag) == _rmse(
            'insert_12mm_s', configs._replace(friction=papers), zero_lag=zero_lag)
