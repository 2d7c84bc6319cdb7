"""Tests of the LuGre-family friction models (002; math.md "LuGre family")."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from needle_common.param_files import config_dir, load_parameter_file
from needle_common.params import ConfigError, check_unknown
from needle_force_estimator.core import friction as fr
from needle_force_estimator.core.friction import (
    MIN_CONTACT_LENGTH,
    ContactTracker,
    FrictionModel,
    beta_iii_a,
    beta_iii_b,
    fit_karnopp,
    model_i_force,
    model_ii_steady_state,
    normal_load_iii_a,
    normal_load_iii_b,
    run,
    stribeck,
)
from needle_force_estimator.core.friction_config import MODELS, FrictionConfig, plateau_intensity

W = 0.0025
LAMBDAS = (0.5, 1.5, 2.5, 5.0)
CASE1 = FrictionConfig()  # 002 Table 4 case 1, Model III-B


def _config(**changes: object) -> FrictionConfig:
    return FrictionConfig.from_parameters({**CASE1.to_parameters(), **changes})


# --------------------------------------------------------------------------- load shapes, beta


def _f_n(zeta: float, length: float, shape: str) -> float:
    """Trapezoidal load intensity with plateau f = 1 (002 eq. 15)."""
    rise = min(zeta / W, 1.0)
    if shape == 'A':
        return rise
    return min(rise, (length - zeta) / W)


def _f_n_slope(zeta: float, length: float, shape: str) -> float:
    if shape == 'A':
        return 1.0 / W if zeta < W else 0.0
    if length <= 2 * W:
        return 1.0 / W if zeta < length / 2 else -1.0 / W
    if zeta < W:
        return 1.0 / W
    return -1.0 / W if zeta > length - W else 0.0


def _quad(function: object, length: float) -> float:
    points = [p for p in (W, length / 2, length - W) if 0.0 < p < length]
    value, _ = quad(function, 0.0, length, points=points, limit=200, epsabs=0.0, epsrel=1e-12)
    return float(value)


@pytest.mark.parametrize('lam', LAMBDAS)
@pytest.mark.parametrize('length', [0.4 * W, W, 1.5 * W, 2 * W, 3 * W, 0.02, 0.076, 0.3])
@pytest.mark.parametrize('shape', ['A', 'B'])
def test_beta_equals_quadrature(shape: str, length: float, lam: float) -> None:
    # beta = Int psi f_n' / Int psi f_n with psi = zeta^lambda (002 eq. 14).
    numerator = _quad(lambda s: s**lam * _f_n_slope(s, length, shape), length)
    denominator = _quad(lambda s: s**lam * _f_n(s, length, shape), length)
    beta = beta_iii_a(length, lam, W) if shape == 'A' else beta_iii_b(length, lam, W)
    assert beta == pytest.approx(numerator / denominator, rel=1e-9)


@pytest.mark.parametrize('length', [0.4 * W, 1.5 * W, 3 * W, 0.076])
@pytest.mark.parametrize('shape', ['A', 'B'])
def test_normal_load_equals_quadrature(shape: str, length: float) -> None:
    load = normal_load_iii_a if shape == 'A' else normal_load_iii_b
    assert load(length, W, 2.0) == pytest.approx(
        2.0 * _quad(lambda s: _f_n(s, length, shape), length), rel=1e-12
    )


@pytest.mark.parametrize('lam', LAMBDAS)
def test_beta_and_load_continuous_at_switch_points(lam: float) -> None:
    for function, switch in ((beta_iii_a, W), (beta_iii_b, 2 * W)):
        below = function(switch * (1 - 1e-12), lam, W)
        above = function(switch * (1 + 1e-12), lam, W)
        assert above == pytest.approx(below, rel=1e-9)
    for load, switch in ((normal_load_iii_a, W), (normal_load_iii_b, 2 * W)):
        assert load(switch * (1 + 1e-12), W, 1.0) == pytest.approx(
            load(switch * (1 - 1e-12), W, 1.0), rel=1e-9
        )


def test_beta_no_contact_and_sign() -> None:
    assert beta_iii_a(0.0, 5.0, W) == 0.0 and beta_iii_b(-1.0, 5.0, W) == 0.0
    assert beta_iii_a(0.05, 5.0, W) > 0.0 > beta_iii_b(0.05, 5.0, W)
    # L >> w: beta_2 -> -(lambda+1)/L, evaluated without cancellation.
    assert beta_iii_b(1e3, 5.0, W) == pytest.approx(-6.0 / 1e3, rel=1e-5)


@pytest.mark.parametrize('model', ['III-A', 'III-B'])
def test_plateau_intensity_normalises_reference_length(model: str) -> None:
    for reference in (0.001, 0.004, 0.076):
        f = plateau_intensity(model, reference, W)
        load = normal_load_iii_a if model == 'III-A' else normal_load_iii_b
        assert load(reference, W, f) == pytest.approx(1.0, rel=1e-14)
    assert plateau_intensity('III-B', 0.076, W) == pytest.approx(1.0 / (0.076 - W))
    assert plateau_intensity('II', 0.076, W) == 1.0


# --------------------------------------------------------------------------- static models


def test_stribeck() -> None:
    assert stribeck(0.0, 0.788, 0.033, 88.0) == 0.788
    assert stribeck(-1.0, 0.788, 0.033, 88.0) == pytest.approx(0.033, abs=1e-30)
    assert stribeck(0.01, 0.788, 0.033, 88.0) == stribeck(-0.01, 0.788, 0.033, 88.0)


@pytest.mark.parametrize('v', [-0.02, -1e-4, 1e-6, 0.003, 0.05])
@pytest.mark.parametrize('length', [1e-4, 0.01, 0.076])
def test_model_i_equals_eq9(v: float, length: float) -> None:
    s0, s2, ms, mc, al = 1272.0, 17.0, 0.711, 0.044, 81.0
    g = mc + (ms - mc) * math.exp(-al * abs(v))
    x = s0 * length / g
    expected = math.copysign(1.0, v) * g * (1 - (1 - math.exp(-x)) / x) + s2 * v  # 002 eq. 9
    assert model_i_force(v, length, s0, s2, ms, mc, al) == pytest.approx(expected, rel=1e-12)
    assert model_i_force(v, length, s0, s2, ms, mc, al, normal_load=2.0) == pytest.approx(
        2.0 * expected, rel=1e-12
    )


@pytest.mark.parametrize('v', [1e-4, 0.003, 0.02])
@pytest.mark.parametrize('length', [1e-4, 0.002, 0.076])
def test_model_i_equals_distributed_steady_state(v: float, length: float) -> None:
    # Steady bristle profile along a uniform contact (002 eq. 6), v > 0: dz/dzeta = 1 - s0 z/g,
    # z(0) = 0; the friction is the mean of s0 z over the contact plus s2 v (F_n = 1).
    s0, s2, ms, mc, al = 1272.0, 17.0, 0.711, 0.044, 81.0
    g = stribeck(v, ms, mc, al)

    def rhs(_: float, y: np.ndarray) -> list[float]:
        return [1.0 - s0 * y[0] / g, s0 * y[0]]

    solution = solve_ivp(rhs, (0.0, length), [0.0, 0.0], rtol=1e-12, atol=1e-15)
    distributed = solution.y[1, -1] / length + s2 * v
    assert model_i_force(v, length, s0, s2, ms, mc, al) == pytest.approx(distributed, rel=1e-8)
    assert model_i_force(-v, length, s0, s2, ms, mc, al) == pytest.approx(-distributed, rel=1e-8)


def test_model_i_limits() -> None:
    assert model_i_force(0.0, 0.076, 1272.0, 17.0, 0.711, 0.044, 81.0) == 0.0
    # L -> 0: the bracket vanishes, leaving the viscous term (series branch, no cancellation).
    assert model_i_force(0.01, 1e-12, 1272.0, 17.0, 0.711, 0.044, 81.0) == pytest.approx(0.17)


def test_model_i_through_friction_model() -> None:
    cfg = _config(model='I', sigma0=1272.0, sigma2=17.0, mu_s=0.711, mu_c=0.044, alpha=81.0)
    model = FrictionModel(cfg)
    out = model.update(0.0, 0.004, 0.03)
    assert out is not None
    assert out.force == pytest.approx(
        model_i_force(0.004, 0.03, 1272.0, 17.0, 0.711, 0.044, 81.0), rel=1e-14
    )
    assert out.normal_load == 1.0
    assert cfg.sigma0 * out.bristle_state + cfg.sigma2 * 0.004 == pytest.approx(out.force)


# --------------------------------------------------------------------------- dynamic models


@pytest.mark.parametrize('v', [-0.01, -0.001, 0.0005, 0.008])
def test_model_ii_converges_to_steady_state(v: float) -> None:
    cfg = _config(model='II', sigma0=1344.0, sigma1=463.0, sigma2=16.0, mu_s=0.735,
                  mu_c=0.034, alpha=92.0)
    stamps = np.arange(60000) * 1e-3  # slowest case: c = sigma0 |v| / g ~ 1 /s
    result = run(stamps, np.full(stamps.size, v), 0.076, cfg)
    expected = model_ii_steady_state(v, 16.0, 0.735, 0.034, 92.0)
    assert result.force[-1] == pytest.approx(expected, rel=1e-9)
    g = stribeck(v, 0.735, 0.034, 92.0)
    assert result.bristle_state[-1] == pytest.approx(math.copysign(g / 1344.0, v), rel=1e-9)


def test_beta_zero_reduces_to_model_ii() -> None:
    """The distributed step with beta = 0 and F_n = 1 is Model II, sample for sample."""
    cfg = _config(model='II')
    rng = np.random.default_rng(3)
    stamps = np.cumsum(rng.uniform(5e-4, 3e-3, 2000))
    v = 0.01 * np.sin(2 * np.pi * 0.3 * stamps) + 1e-3 * rng.standard_normal(stamps.size)
    model_ii = run(stamps, v, 0.076, cfg)
    g_of = [stribeck(x, cfg.mu_s, cfg.mu_c, cfg.alpha) for x in v]
    z = 0.0
    for i in range(stamps.size):
        dt = 0.0 if i == 0 else stamps[i] - stamps[i - 1]
        z, z_dot = fr._PY.bristle_step(z, v[i], dt, 0.0, cfg.sigma0, g_of[i],
                                       cfg.mu_s / cfg.sigma0)
        force = cfg.sigma0 * z + cfg.sigma1 * z_dot + cfg.sigma2 * v[i]
        assert force == model_ii.force[i]
    # And III-B is the same step with its beta(L) and F_n(L).
    length = 0.03
    model_iii = run(stamps, v, length, CASE1)
    beta = beta_iii_b(length, CASE1.shape_exponent, CASE1.ramp_width)
    load = normal_load_iii_b(length, CASE1.ramp_width, CASE1.intensity)
    z = 0.0
    for i in range(stamps.size):
        dt = 0.0 if i == 0 else stamps[i] - stamps[i - 1]
        g = stribeck(v[i], CASE1.mu_s, CASE1.mu_c, CASE1.alpha)
        z, z_dot = fr._PY.bristle_step(z, v[i], dt, beta, CASE1.sigma0, g,
                                       CASE1.mu_s / CASE1.sigma0)
        force = load * (CASE1.sigma0 * z + CASE1.sigma1 * z_dot + CASE1.sigma2 * v[i])
        assert force == pytest.approx(model_iii.force[i], rel=1e-14, abs=1e-15)


@pytest.mark.parametrize('model', ['II', 'III-A', 'III-B'])
@pytest.mark.parametrize(('v', 'length'), [(0.004, 0.03), (-0.004, 0.03), (-0.002, 0.004)])
def test_exact_update_matches_fine_euler(model: str, v: float, length: float) -> None:
    cfg = _config(model=model)
    dt = 0.01
    z0 = 2e-4
    beta = {'II': 0.0, 'III-A': beta_iii_a(length, cfg.shape_exponent, W),
            'III-B': beta_iii_b(length, cfg.shape_exponent, W)}[model]
    g = stribeck(v, cfg.mu_s, cfg.mu_c, cfg.alpha)
    z_exact, z_dot = fr._PY.bristle_step(z0, v, dt, beta, cfg.sigma0, g, 1.0)
    steps = 200000
    h = dt / steps
    z = z0
    c = cfg.sigma0 * abs(v) / g - beta * v
    for _ in range(steps):
        z += h * (v - c * z)
    assert z_exact == pytest.approx(z, rel=1e-5)
    assert z_dot == pytest.approx(v - c * z_exact, rel=1e-12)


def test_batch_equals_per_sample() -> None:
    rng = np.random.default_rng(4)
    n = 4000
    stamps = np.cumsum(rng.uniform(5e-4, 2e-3, n))
    v = 0.01 * np.sin(2 * np.pi * 0.2 * stamps) + 5e-4 * rng.standard_normal(n)
    length = np.clip(0.04 + 0.04 * np.sin(2 * np.pi * 0.1 * stamps), 0.0, None)
    length[1000:1100] = 0.0
    v[[10, 20]] = np.nan
    length[30] = np.inf
    stamps[3000:] -= 2.0
    for model in MODELS:
        cfg = _config(model=model, contact_mode='tracked')
        batch = run(stamps, v, length, cfg)
        friction = FrictionModel(cfg)
        for i in range(n):
            out = friction.update(float(stamps[i]), float(v[i]), float(length[i]))
            assert (out is not None) == batch.valid[i]
            if out is not None:
                assert out.force == batch.force[i]
                assert out.bristle_state == batch.bristle_state[i]
                assert out.normal_load == batch.normal_load[i]
                assert out.contact_length == batch.contact_length[i]
        assert batch.reset[[0, 3000]].all() and batch.reset.sum() == 2
        assert not batch.valid[[10, 20, 30]].any()


def test_process_continues_state() -> None:
    stamps = np.arange(3000) * 1e-3
    v = 0.005 * np.sin(2 * np.pi * 0.5 * stamps)
    whole = run(stamps, v, 0.05)
    model = FrictionModel()
    parts = [model.process(stamps[:1234], v[:1234], 0.05), model.process(stamps[1234:], v[1234:],
                                                                           0.05)]
    np.testing.assert_array_equal(np.concatenate([p.force for p in parts]), whole.force)


def test_first_sample_and_backwards_stamp() -> None:
    model = FrictionModel()
    first = model.update(3.0, 0.002, 0.076)
    assert first is not None
    assert first.bristle_state == 0.0
    assert first.force == pytest.approx(CASE1.sigma1 * 0.002 + CASE1.sigma2 * 0.002, rel=1e-12)
    for i in range(1, 500):
        model.update(3.0 + i * 1e-3, 0.002, 0.076)
    assert model.bristle_state > 0.0
    back = model.update(1.0, 0.002, 0.076)
    assert back is not None and back.bristle_state == 0.0


@pytest.mark.parametrize(
    'bad', [(math.nan, 0.0, 0.05), (1.0, math.inf, 0.05), (1.0, 0.0, math.nan)]
)
def test_non_finite_input_leaves_state_untouched(bad: tuple[float, float, float]) -> None:
    model = FrictionModel()
    for i in range(100):
        model.update(i * 1e-3, 0.003, 0.05)
    z = model.bristle_state
    assert model.update(*bad) is None
    assert model.bristle_state == z
    reference = FrictionModel()
    for i in range(101):
        expected = reference.update(i * 1e-3, 0.003, 0.05)
    assert model.update(0.1, 0.003, 0.05) == expected


def test_no_contact_clears_state() -> None:
    model = FrictionModel(_config(contact_mode='tracked'))
    for i in range(100):
        model.update(i * 1e-3, 0.003, 0.05)
    for length in (0.0, MIN_CONTACT_LENGTH, -0.01):
        out = model.update(1.0 + length, 0.003, length)
        assert out is not None
        assert (out.force, out.bristle_state, out.normal_load) == (0.0, 0.0, 0.0)
        assert model.bristle_state == 0.0


@pytest.mark.parametrize('model', MODELS)
def test_adversarial_inputs_stay_finite_and_bounded(model: str) -> None:
    cfg = _config(model=model, contact_mode='tracked')
    bound = cfg.mu_s / cfg.sigma0
    friction = FrictionModel(cfg)
    stamp = 0.0
    cases = [(1e-9, -1.0), (1e-9, 1.0), (2e-6, -1.0), (1e-4, -0.5), (1e-4, 0.0), (0.076, 0.0),
             (0.001, -1e6), (0.001, 1e6), (5.0, -1.0), (1e-5, 1e-300), (0.002, -0.01)]
    for length, v in cases:
        for dt in (0.0, 1e-3, 1e9, 1e-300):
            stamp += dt
            out = friction.update(stamp, v, length)
            assert out is not None
            assert all(math.isfinite(value) for value in out)
            assert abs(out.bristle_state) <= bound * (1 + 1e-12)


def test_retracting_at_tiny_length_is_clamped() -> None:
    """III-B, c < 0 (tiny L, v < 0): the state saturates at -mu_s/sigma0 instead of blowing up."""
    length = 1e-4
    v = -0.002
    beta = beta_iii_b(length, CASE1.shape_exponent, W)
    g = stribeck(v, CASE1.mu_s, CASE1.mu_c, CASE1.alpha)
    assert CASE1.sigma0 * abs(v) / g - beta * v < 0.0
    stamps = np.arange(5000) * 1e-3
    result = run(stamps, np.full(stamps.size, v), length)
    assert np.isfinite(result.force).all()
    assert result.bristle_state[-1] == pytest.approx(-CASE1.mu_s / CASE1.sigma0)
    load = normal_load_iii_b(length, W, CASE1.intensity)
    # Held at the bound: dz/dt = 0, so F = F_n (sigma0 z + sigma2 v).
    assert result.force[-1] == pytest.approx(load * (-CASE1.mu_s + CASE1.sigma2 * v))


def test_zero_velocity_holds_state() -> None:
    model = FrictionModel()
    for i in range(300):
        model.update(i * 1e-3, 0.004, 0.076)
    z = model.bristle_state
    out = model.update(10.0 - 9.0, 0.0, 0.076)
    assert out is not None
    assert out.bristle_state == z
    assert out.force == pytest.approx(out.normal_load * CASE1.sigma0 * z, rel=1e-14)


# --------------------------------------------------------------------------- Karnopp


def test_fit_karnopp_recovers_parameters() -> None:
    rng = np.random.default_rng(5)
    v = rng.uniform(-0.01, 0.01, 5000)
    force = 0.12 * np.sign(v) + 9.0 * v + 1e-3 * rng.standard_normal(v.size)
    force[::100] = np.nan
    coulomb, viscous = fit_karnopp(v, force)
    assert coulomb == pytest.approx(0.12, abs=1e-4)
    assert viscous == pytest.approx(9.0, rel=1e-3)
    exact = fit_karnopp(v[1::100], 0.12 * np.sign(v[1::100]) + 9.0 * v[1::100])
    assert exact == pytest.approx((0.12, 9.0), rel=1e-12)


def test_fit_karnopp_errors() -> None:
    with pytest.raises(ConfigError, match='usable samples'):
        fit_karnopp([0.01], [0.1])
    with pytest.raises(ConfigError, match='usable samples'):
        fit_karnopp([0.01, 0.01], [0.1, 0.1])  # sign(v) and v collinear
    with pytest.raises(ConfigError, match='one length'):
        fit_karnopp([0.01, 0.02], [0.1])


def test_karnopp_model() -> None:
    model = FrictionModel(_config(model='karnopp', karnopp_coulomb=0.1, karnopp_viscous=5.0))
    out = model.update(0.0, -0.01, 0.05)
    assert out is not None and out.force == pytest.approx(-0.1 - 0.05)
    out = model.update(0.001, 0.0, 0.05)
    assert out is not None and out.force == 0.0


# --------------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ('changes', 'pattern'),
    [
        ({'model': 'IV'}, r"^model='IV': must be one of 'I', 'II', 'III-A', 'III-B', 'karnopp'$"),
        ({'sigma0': -1.0}, r'^sigma0=-1\.0: must be > 0\.0$'),
        ({'sigma1': -1.0}, r'^sigma1=-1\.0: must be >= 0\.0$'),
        ({'mu_s': 0.01, 'mu_c': 0.033},
         r'^mu_s=0\.01: must be >= 0\.033 \(static friction must be >= mu_c=0\.033\)$'),
        ({'mu_c': 0.0}, r'^mu_c=0\.0: must be > 0\.0'),
        ({'alpha': -5.0}, r'^alpha=-5\.0: must be >= 0\.0$'),
        ({'lambda': 0.0}, r'^lambda=0\.0: must be > 0\.0$'),
        ({'ramp_width': 0.0}, r'^ramp_width=0\.0: must be > 0\.0$'),
        ({'reference_length': -0.076}, r'^reference_length=-0\.076: must be > 0\.0$'),
        ({'contact_mode': 'auto'}, r"^contact_mode='auto': must be one of"),
        ({'contact_length': 0.0},
         r"^contact_length=0\.0: must be > 1e-06 when contact_mode='fixed'"),
        ({'tissue_thickness': -1.0}, r'^tissue_thickness=-1\.0: must be >= 0\.0'),
        ({'velocity_source': 'medium'},
         r"^velocity_source='medium': must be one of 'auto', 'slow', 'fast'$"),
        ({'sigma2': 'x'}, r"^sigma2='x': must be a number$"),
        ({'karnopp_coulomb': -0.1}, r'^karnopp_coulomb=-0\.1: must be >= 0\.0$'),
    ],
)
def test_config_errors(changes: dict[str, object], pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        FrictionConfig.from_parameters(changes)


def test_config_round_trip_and_lambda_name() -> None:
    params = CASE1.to_parameters()
    assert params['lambda'] == 5.0 and 'shape_exponent' not in params
    assert FrictionConfig.from_parameters(params) == CASE1
    assert FrictionConfig.from_parameters({'contact_mode': 'tracked', 'contact_length': 0.0})
    assert FrictionConfig.from_parameters({'karnopp_viscous': -3.0}).karnopp_viscous == -3.0


PRESETS = sorted(config_dir().glob('paper_case*.yaml'))


def test_presets_exist() -> None:
    assert len(PRESETS) == 12


@pytest.mark.parametrize('path', PRESETS, ids=lambda p: p.stem)
def test_presets_load(path: Path) -> None:
    params = load_parameter_file(path, 'friction_estimator')
    check_unknown(params, FrictionConfig.parameter_names(), context=path.name)
    cfg = FrictionConfig.from_parameters(params)
    expected_model = {'': 'III-B', '_model_ii': 'II', '_model_i': 'I'}[
        path.stem[len('paper_caseN'):]
    ]
    assert cfg.model == expected_model
    assert all(isinstance(params[name], float) for name in ('sigma0', 'sigma2', 'mu_s', 'alpha'))
    if cfg.model == 'III-B':
        assert cfg.intensity * (cfg.reference_length - cfg.ramp_width) == pytest.approx(1.0)


def test_case1_preset_matches_defaults() -> None:
    params = load_parameter_file(config_dir() / 'paper_case1.yaml', 'friction_estimator')
    # the Gellan presets drive the model with the needle velocity (see the file's comment), the
    # bristle state integrating it (the papers' estimator, set explicitly)
    assert FrictionConfig.from_parameters(params) == replace(CASE1, velocity_source='fast',
                                                             bristle_drive='velocity')


# --------------------------------------------------------------------------- contact tracking


def test_contact_tracker_modes() -> None:
    fixed = ContactTracker(_config(contact_length=0.05))
    assert fixed.contact_length(123.0) == 0.05
    tracked = ContactTracker(_config(contact_mode='tracked', entry_position=0.01,
                                     tissue_thickness=0.076))
    assert tracked.contact_length(0.0) == 0.0
    assert tracked.contact_length(0.04) == pytest.approx(0.03)
    assert tracked.contact_length(0.2) == 0.076  # through the far face
    assert math.isnan(tracked.contact_length(math.nan))
    np.testing.assert_allclose(tracked.contact_lengths([0.0, 0.04, 0.2]), [0.0, 0.03, 0.076])
    semi = ContactTracker(_config(contact_mode='tracked', tissue_thickness=0.0))
    assert semi.contact_length(0.5) == 0.5
    detected = ContactTracker(_config(contact_mode='detected', entry_position=0.01))
    assert detected.entry_position is None
    assert detected.contact_length(0.05) == 0.0
    np.testing.assert_array_equal(detected.contact_lengths([0.05, 0.06]), [0.0, 0.0])
    detected.set_entry(0.03)
    assert detected.contact_length(0.05) == pytest.approx(0.02)
    detected.clear_entry()
    assert detected.contact_length(0.05) == 0.0
    with pytest.raises(ConfigError, match='entry_position=nan'):
        detected.set_entry(math.nan)
