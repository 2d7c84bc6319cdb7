"""Properties of the simulator's ground truth: one continuous tissue, holds that relax as measured.

The tissue bodies are nodes of one displacement field along the path (linear between their
centres), so the tip's material depth, the cut length, the contact length and the tip force
move with the needle and the tissue and never jump because of the discretisation; after the
needle stops, the tip zone relaxes (SLS) and cutting resumes only when the needle advances into
uncut tissue; a slow crack ends with more compression to relax. Every figure here is measured
from the simulator core (no ROS).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import curve_fit

from needle_robot_sim.simulator import Simulator, load_preset

#: A step's change beyond the needle's own [m]: the tissue's motion in one 1 ms step (a tissue
#: running at 100 mm/s relative to the needle; the discretisation jumped by 9-18 mm).
TISSUE_STEP = 1e-4
#: A collapse of the true tip force: from above HIGH to below LOW within WINDOW steps.
HIGH, LOW, WINDOW = 0.3, 0.05, 20


def _run(preset: str, **over: object):
    rec = Simulator({**load_preset(preset), **over, 'seed': 21}).run(record=True)
    assert rec is not None
    return rec


@pytest.fixture(scope='module', params=['porcine_tissue', 'porcine_liver'])
def insertion(request: pytest.FixtureRequest):
    """The preset's own insert-hold-retract profile (porcine_tissue: the demo's)."""
    return request.param, _run(request.param)


def _steps_without_rupture(truth: dict[str, np.ndarray]) -> np.ndarray:
    event = truth['puncture_event'] > 0.0
    return ~(event[1:] | event[:-1])


def test_cut_and_contact_length_move_only_with_the_needle_and_the_tissue(insertion) -> None:
    # a rupture lets the deformed surface spring back along the shaft (a physical step);
    # anywhere else the cut length (deepest material point reached) and the contact length
    # change by at most the needle's step plus the tissue's motion in that step
    name, rec = insertion
    truth = rec.truth
    needle = np.abs(np.diff(truth['tip_depth']))
    steady = _steps_without_rupture(truth)
    for field in ('max_depth', 'contact_length'):
        change = np.abs(np.diff(truth[field]))
        excess = (change - needle - TISSUE_STEP)[steady]
        worst = int(np.argmax(excess))
        assert excess[worst] <= 0.0, (name, field, float(change[steady][worst]),
                                      float(rec.time[1:][steady][worst]))


def test_tip_material_depth_is_the_needle_less_the_tissue(insertion) -> None:
    name, rec = insertion
    truth = rec.truth
    material = truth['tip_material_depth']
    np.testing.assert_allclose(material, truth['tip_depth'] - truth['tip_tissue_displacement'],
                               rtol=0, atol=1e-12)
    step = np.abs(np.diff(material))
    bound = np.abs(np.diff(truth['tip_depth'])) + TISSUE_STEP
    assert np.all(step <= bound), (name, float(np.max(step - bound)))


def test_true_tip_force_does_not_switch_while_the_needle_advances(insertion) -> None:
    # at constant insertion speed the force on the tip never collapses and recovers: the only
    # drops are the ruptures (the truth's puncture events)
    name, rec = insertion
    truth = rec.truth
    tip = truth['cutting_force'] + truth['puncture_force']
    advancing = truth['needle_velocity'] > 1e-3
    event = truth['puncture_event'] > 0.0
    collapses = [i for i in np.flatnonzero(tip[:-WINDOW] > HIGH)
                 if tip[i + WINDOW] < LOW and advancing[i:i + WINDOW].all()
                 and not event[i:i + WINDOW + 1].any()]
    assert collapses == [], (name, rec.time[collapses[:5]])
    # and its rate keeps its sign while cutting at constant speed (no on/off flicker)
    cutting = (truth['phase'] == 2) & advancing
    rate = np.sign(np.diff(tip))[cutting[1:] & cutting[:-1]]
    rate = rate[rate != 0.0]
    assert np.count_nonzero(np.diff(rate)) <= 0.01 * rate.size, name


def test_force_balance_on_every_sample(insertion) -> None:
    # truth: interaction = friction + cutting + puncture, noise-free force.z = interaction +
    # inertial; the measured force.z differs by the sensor's noise, bias and quantisation only
    name, rec = insertion
    truth = rec.truth
    np.testing.assert_allclose(truth['interaction_force'], truth['friction_force']
                               + truth['cutting_force'] + truth['puncture_force'], atol=1e-12)
    np.testing.assert_allclose(truth['force_z_true'], truth['interaction_force']
                               + truth['inertial_force'], atol=1e-12)
    quiet = _run(name, **{'ft.force_noise_std': 0.0, 'ft.bias_std': 0.0,
                          'ft.force_resolution': 0.0, 'ft.filter_window': 1})
    np.testing.assert_allclose(quiet.wrench[:, 2], quiet.truth['force_z_true'], atol=1e-9)
    noise = rec.wrench[:, 2] - truth['force_z_true']
    assert np.sqrt(np.mean(noise ** 2)) < 0.05, name  # sensor noise, bias and its filter


#: 003 eqs. 2-4 (Fig. 21): the held needle's force after insertions into porcine liver at
#: 1.016, 12.7 and 25.4 mm/s decays as a exp(-b t) + c with these a [N] and b [1/s] (003's
#: numbers; the slow hold's larger a is the compression ahead of the slow crack, tissue.py).
HOLDS_003 = [(0.001016, 0.3799, 1.0841), (0.0127, 0.1886, 0.9865), (0.0254, 0.2056, 0.8150)]


@pytest.mark.parametrize(('speed', 'amplitude', 'rate'), HOLDS_003)
def test_liver_hold_relaxes_as_003_measured(speed: float, amplitude: float, rate: float) -> None:
    rec = _run('porcine_liver', **{'profile': 'insert_hold_retract', 'profile.speed': speed,
                                   'profile.depth': 0.09, 'profile.hold_time': 10.0,
                                   'profile.retract': False})
    truth = rec.truth
    held = np.flatnonzero(np.abs(truth['commanded_depth'] - truth['commanded_depth'][-1])
                          < 1e-9)[0]
    window = slice(held, held + 9500)
    t = rec.time[window] - rec.time[held]
    (a, b, _), _ = curve_fit(lambda x, a, b, c: a * np.exp(-b * x) + c, t,
                             rec.wrench[window, 2], p0=(0.3, 1.0, 0.5))
    assert a == pytest.approx(amplitude, rel=0.3)
    assert b == pytest.approx(rate, rel=0.3)
    # no cutting in the hold: the tip zone relaxes instead
    assert not np.any(truth['phase'][window] == 2)


def test_nothing_is_cut_while_the_needle_withdraws(insertion) -> None:
    name, rec = insertion
    truth = rec.truth
    withdrawing = truth['needle_velocity'] < -1e-3
    assert not np.any(truth['cutting_force'][withdrawing] > 0.0), name
    assert not np.any(np.diff(truth['max_depth'])[withdrawing[1:]] > 0.0), name
