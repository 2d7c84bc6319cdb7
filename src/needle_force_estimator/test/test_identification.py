"""Unit tests of the identification core (no ROS): fits to known parameters, splits, scores."""

from __future__ import annotations

import numpy as np
import pytest

from needle_force_estimator import identify as ident
from needle_force_estimator.core.friction import ContactTracker
from needle_force_estimator.core.friction_config import FrictionConfig
from needle_force_estimator.core.observer_config import ObserverConfig

BASE = FrictionConfig(contact_mode='tracked', entry_position=0.0, tissue_thickness=0.076,
                      velocity_source='fast')
TRUE = {'sigma0': 900.0, 'sigma1': 300.0, 'sigma2': 12.0, 'mu_s': 0.6, 'mu_c': 0.15,
        'alpha': 250.0, 'lambda': 2.0}
MASS = 0.02


def _recording(truth: dict[str, float], *, centre: float, amplitude: float, frequency: float,
               cycles: float, noise: float, seed: int = 1) -> ident.Recording:
    """Synthetic bag: 1 kHz joint, 200 Hz wrench with force.z = F_f(truth) + m a + noise."""
    t_joint = np.arange(1, int(cycles / frequency * 1000) + 1) * 1e-3
    position = centre + amplitude * np.sin(2 * np.pi * frequency * t_joint)
    t_wrench = t_joint[4::5]
    rec = ident.make_recording('synthetic', t_joint, position, t_wrench, np.zeros(t_wrench.size),
                               observer_config=ObserverConfig(fast_gains=(400.0, 40000.0)),
                               friction_config=BASE, mass=MASS)
    force = ident.simulate(rec, ident.model_config(BASE, 'III-B', truth))
    rng = np.random.default_rng(seed)
    force_z = force + MASS * rec.acceleration + noise * rng.standard_normal(force.size)
    return ident.Recording(rec.name, rec.stamps, rec.position, rec.velocity_fast,
                           rec.velocity_slow, rec.acceleration, force_z, rec.contact_length,
                           MASS, rec.joint_stamps, rec.joint_positions, rec.observer_config,
                           'fast')


@pytest.fixture(scope='module')
def varying() -> ident.Recording:
    """Contact length 15..61 mm (the tip moves inside the tissue): every parameter matters."""
    return _recording(TRUE, centre=0.038, amplitude=0.023, frequency=0.08, cycles=2, noise=2e-3)


def test_iii_b_recovers_true_parameters_from_starts_50_percent_off(varying):
    start = {name: value * (1.5 if k % 2 else 0.5) for k, (name, value) in enumerate(TRUE.items())}
    start['mu_s'] = TRUE['mu_s'] * 1.5
    start['lambda'] = 4.0  # 100 % off
    fit = ident.fit_model([(varying, np.ones(varying.size, bool))], 'III-B', BASE,
                          starts=[start])
    for name, value in TRUE.items():
        assert fit.values[name] == pytest.approx(value, rel=0.05), name
    assert fit.rmse < 2.5e-3  # the noise level
    # every parameter matters here: none is left open, none trades off fully against another
    assert fit.undetermined == ()
    assert set(fit.correlation) <= set(TRUE)
    assert all(abs(r) <= ident.STRONG_CORRELATION for _, r in fit.correlation.values())
    assert all(low == high for low, high in fit.spread.values())  # one start: its value


def test_data_start_is_derived_from_the_data_not_a_preset():
    rec = _recording(TRUE, centre=0.126, amplitude=0.025, frequency=0.08, cycles=2, noise=2e-3)
    start = ident.data_start([(rec, np.ones(rec.size, bool))], 'III-B', BASE)
    preset = FrictionConfig()
    for name in ('sigma0', 'mu_s', 'mu_c', 'alpha', 'sigma2'):
        assert start[name] != pytest.approx(getattr(preset, name), rel=0.05)
    # within a factor of 3 of the truth: the starts are meaningful
    for name in ('sigma0', 'sigma2'):
        assert TRUE[name] / 3 < start[name] < 3 * TRUE[name], name
    assert start['mu_s'] >= start['mu_c'] > 0.0


def test_model_ii_fit_and_karnopp_on_constant_contact():
    truth = {**TRUE}
    rec = _recording(truth, centre=0.126, amplitude=0.025, frequency=0.08, cycles=2, noise=2e-3)
    ident.check_identification(rec, BASE)
    segment = [(rec, np.ones(rec.size, bool))]
    fit_ii = ident.fit_model(segment, 'II', BASE, n_starts=2)
    karnopp = ident.fit_karnopp_model(segment)
    # at constant L = L_id Model II differs from III-B only by beta(L_id) v z: a close fit
    assert fit_ii.rmse < 10e-3
    assert karnopp.rmse > 3 * fit_ii.rmse  # the static benchmark misses the loop
    assert fit_ii.values['mu_s'] >= fit_ii.values['mu_c'] > 0.0


def test_cycles_and_rmse_ranges(varying):
    masks = ident.cycle_masks(varying)
    assert len(masks) == 2
    assert not np.any(masks[0] & masks[1])
    assert int(sum(m.sum() for m in masks)) == varying.size
    speed = np.abs(varying.velocity_fast)
    error = np.where(speed > 0.5 * speed.max(), 2.0, 1.0)
    row = ident.rmse_row(varying.velocity_fast, error)
    assert row.low == pytest.approx(1.0)
    assert row.high == pytest.approx(2.0)


def test_bad_recordings_are_refused(varying):
    with pytest.raises(ident.IdentificationError, match='cutting'):
        ident.check_identification(varying, BASE)  # the tip goes beyond its first depth
    still = _recording(TRUE, centre=0.126, amplitude=0.0, frequency=0.08, cycles=1, noise=0.0)
    with pytest.raises(ident.IdentificationError, match='no motion'):
        ident.check_identification(still, BASE)
    outside = FrictionConfig(contact_mode='tracked', entry_position=0.2, tissue_thickness=0.076)
    moving = _recording(TRUE, centre=0.126, amplitude=0.02, frequency=0.08, cycles=1, noise=0.0)
    with pytest.raises(ident.IdentificationError, match='leaves the tissue'):
        ident.check_identification(
            ident.Recording(moving.name, moving.stamps, moving.position, moving.velocity_fast,
                            moving.velocity_slow, moving.acceleration, moving.force_z,
                            ContactTracker(outside).contact_lengths(moving.position),
                            MASS, moving.joint_stamps, moving.joint_positions), outside)


def test_slow_gain_choice_prefers_the_velocity_that_drove_the_truth():
    # truth driven by the needle velocity (rigid tissue): a slow, lagging v_s fits worse
    rec = _recording(TRUE, centre=0.126, amplitude=0.025, frequency=0.08, cycles=1, noise=1e-3)
    best, table = ident.choose_slow_gain([rec], BASE, grid=[5.0, 50.0, 400.0])
    assert best == 400.0
    assert table[0][1] > table[-1][1]


TISSUE_BASE = FrictionConfig(contact_mode='tracked', entry_position=0.0, tissue_thickness=0.12,
                             velocity_source='fast', bristle_drive='displacement',
                             tissue='kelvin_voigt', tissue_stiffness=1.0, tissue_damping=1.0)
TISSUE_TRUE = {'sigma0': 2000.0, 'sigma1': 100.0, 'sigma2': 20.0, 'mu_s': 0.5, 'mu_c': 0.5,
               'alpha': 0.0, 'lambda': 2.0, 'tissue_stiffness': 300.0, 'tissue_damping': 60.0}


def test_tissue_state_is_recovered_from_an_insertion_retraction() -> None:
    """Insert 60 mm (cutting), hold, retract: the fit on the retraction alone (tip behind its
    deepest point, friction only) recovers the tissue's k_t, c_t and the friction values."""
    dt = 1e-3
    t = np.arange(1, 14001) * dt
    speed = 0.0127
    t_in, t_hold = 0.06 / speed, 3.0
    depth = np.where(t < t_in, speed * t,
                     np.where(t < t_in + t_hold, 0.06,
                              np.maximum(0.06 - speed * (t - t_in - t_hold), 0.005)))
    t_wrench = t[4::5]
    rec = ident.make_recording('insertion', t, depth, t_wrench, np.zeros(t_wrench.size),
                               observer_config=ObserverConfig(fast_gains=(400.0, 40000.0)),
                               friction_config=TISSUE_BASE, mass=MASS)
    truth = ident.simulate(rec, ident.model_config(TISSUE_BASE, 'III-B', TISSUE_TRUE))
    rng = np.random.default_rng(3)
    cutting = 0.3 * ident.cutting_mask(rec, TISSUE_BASE)  # a tip force while advancing
    force_z = truth + cutting + MASS * rec.acceleration + 2e-3 * rng.standard_normal(truth.size)
    rec = ident.Recording(rec.name, rec.stamps, rec.position, rec.velocity_fast,
                          rec.velocity_slow, rec.acceleration, force_z, rec.contact_length,
                          MASS, rec.joint_stamps, rec.joint_positions, rec.observer_config,
                          'fast')
    ident.check_identification(rec, TISSUE_BASE, tip_free=True)
    with pytest.raises(ident.IdentificationError, match='cutting'):
        ident.check_identification(rec, TISSUE_BASE)
    free = ident.tip_free_mask(rec, TISSUE_BASE)
    assert not np.any(free & (cutting > 0))
    assert free.sum() > 500
    start = {name: value * (1.4 if k % 2 else 0.7) for k, (name, value)
             in enumerate(TISSUE_TRUE.items())}
    fit = ident.fit_model([(rec, free)], 'III-B', TISSUE_BASE, starts=[start], stribeck=False)
    for name in ('tissue_stiffness', 'tissue_damping', 'mu_c', 'sigma2'):
        assert fit.values[name] == pytest.approx(TISSUE_TRUE[name], rel=0.05), name
    assert fit.values['mu_s'] == fit.values['mu_c'] and fit.values['alpha'] == 0.0
    assert fit.rmse < 3e-3  # the noise level
    # one retraction at one speed: F_f = F_n(L) (mu_c + sigma2 v) while sliding, so the fit
    # can trade mu_c against sigma2 (it stays near the truth only because it starts there);
    # the tissue state is determined by the retraction's transient
    print(f'undetermined: {fit.undetermined}; correlations: {fit.correlation}')
    assert {'mu_c', 'sigma2'} <= set(fit.undetermined)
    assert abs(fit.correlation['mu_c'][1]) > ident.STRONG_CORRELATION
    assert not {'tissue_stiffness', 'tissue_damping'} & set(fit.undetermined)


def test_a_parameter_at_a_bound_is_not_determined() -> None:
    # the bound places it there, not the data: the report says "no (at a bound)"
    from needle_force_estimator.identify.fit import Fit, _undetermined
    from needle_force_estimator.identify.report import determination_table

    spread = {'mu_c': (1e-9, 1e-9), 'sigma0': (1000.0, 1010.0), 'sigma1': (300.0, 310.0)}
    correlation = {'sigma0': ('sigma1', 0.5), 'sigma1': ('sigma0', 0.5)}
    scale = {'mu_c': 0.03, 'sigma0': 1000.0, 'sigma1': 300.0}
    open_ = _undetermined(spread, correlation, scale, frozenset({'mu_c'}))
    assert open_ == ('mu_c',)
    fit = Fit('III-B', {'mu_c': 1e-9, 'sigma0': 1005.0, 'sigma1': 305.0}, 0.01, 100,
              spread=spread, correlation=correlation, undetermined=open_)
    table = determination_table('Model III-B', fit)
    assert '| mu_c | N | 1e-09 .. 1e-09 | - (at a bound) | **no** (at a bound) |' in table
    assert '| sigma0 |' in table and table.count('| yes |') == 2
