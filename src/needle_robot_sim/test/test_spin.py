"""A spinning needle: the vector LuGre bristle, the friction torque, the truth and the profiles.

The slip at the shaft surface is ``u = (v_rel, omega r)`` (math.md, a spinning needle); the
bristle update is checked against its closed forms, the spin-free path against the 1-D update
bit for bit, and the simulator's truth, wrench and profiles against their definitions.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from needle_robot_sim import tissue as ts
from needle_robot_sim.kinematics import ROTATION
from needle_robot_sim.profiles import ProfileConfig, build_profile
from needle_robot_sim.simulator import TRUTH_FIELDS, SimConfigError, Simulator, load_preset

MSG = Path(__file__).resolve().parents[2] / 'needle_msgs' / 'msg' / 'InsertionTruth.msg'
QUIET = {'ft.force_noise_std': 0.0, 'ft.torque_noise_std': 0.0, 'ft.bias_std': 0.0,
         'ft.force_resolution': 0.0, 'ft.torque_resolution': 0.0}
#: Gellan A, needle A (002 Table 2, III-B) as one layer of the per-layer table.
LAYER = {'SIGMA0': 1203.0, 'SIGMA1': 374.0, 'SIGMA2': 14.0, 'MU_S': 0.788, 'MU_C': 0.033,
         'ALPHA': 88.0}
DT = 1e-3
R_18GA = 0.635e-3  # m: half of 18 GA's 1.27 mm outer diameter (002's needle A)
SPIN = 4.0 * math.pi  # rad/s: 2 rev/s


def _layer_table() -> np.ndarray:
    lp = np.zeros((1, len(ts.Layer)))
    for name, value in LAYER.items():
        lp[0, ts.Layer[name]] = value
    return lp


def _g(speed: float) -> float:
    return LAYER['MU_C'] + (LAYER['MU_S'] - LAYER['MU_C']) * math.exp(-LAYER['ALPHA'] * speed)


def _group_friction_1d(v: float, w_sum: float, wz_sum: float, wz_prev: float, lp: np.ndarray,
                       dt: float) -> tuple[float, float, float]:
    """The 1-D group update as it was before the spin (the reference of the bit-for-bit test)."""
    s0, s1, s2 = lp[0, ts.Layer.SIGMA0], lp[0, ts.Layer.SIGMA1], lp[0, ts.Layer.SIGMA2]
    av = abs(v)
    g = lp[0, ts.Layer.MU_C] + (lp[0, ts.Layer.MU_S] - lp[0, ts.Layer.MU_C]) * math.exp(
        -lp[0, ts.Layer.ALPHA] * av)
    c = s0 * av / g
    cdt = c * dt
    if cdt < 1e-12:
        e = 1.0 - cdt
        a = v * dt
    else:
        e = math.exp(-cdt)
        a = v * (-math.expm1(-cdt)) / c
    force = (s0 + s1 / dt) * (a * w_sum + e * wz_sum) - (s1 / dt) * wz_prev + s2 * v * w_sum
    return force, a, e


def _steady(v: float, vt: float, steps: int = 20000) -> tuple[float, float, float, float]:
    """One element of unit load held at the slip (v, vt) until steady: (F, Ft, z, zt)."""
    lp = _layer_table()
    z = zt = 0.0
    f = ft = 0.0
    for _ in range(steps):
        f, ft, a, at, e = ts.group_friction(v, vt, 1.0, z, z, zt, zt, lp, 0, DT)
        z, zt = a + e * z, at + e * zt
    return f, ft, z, zt


@pytest.mark.parametrize(('v', 'omega'), [(0.0127, SPIN), (0.005, 10.0 * SPIN),
                                          (-0.008, SPIN), (0.0127, -0.5 * SPIN),
                                          (0.0, SPIN)])
def test_steady_sliding_equals_the_closed_form(v: float, omega: float) -> None:
    # steady sliding: f = g(|u|) u/|u| + sigma2 u per unit load (math.md), both components
    vt = omega * R_18GA
    speed = math.hypot(v, vt)
    f, ft, z, zt = _steady(v, vt)
    assert f == pytest.approx(_g(speed) * v / speed + LAYER['SIGMA2'] * v, rel=1e-12, abs=1e-15)
    assert ft == pytest.approx(_g(speed) * vt / speed + LAYER['SIGMA2'] * vt, rel=1e-12)
    # the bristle at z_ss = g(|u|) u / (sigma0 |u|)
    assert math.hypot(z, zt) == pytest.approx(_g(speed) / LAYER['SIGMA0'], rel=1e-12)


def test_spin_lowers_the_axial_friction_of_steady_sliding() -> None:
    v = 0.0127
    f0, ft0, _, _ = _steady(v, 0.0)
    f1, ft1, _, _ = _steady(v, SPIN * R_18GA)
    assert ft0 == 0.0
    assert f1 < 0.9 * f0  # 8.0 mm/s of tangential slip beside 12.7 mm/s
    assert ft1 > 0.0


def test_one_step_is_the_exact_solution_for_a_held_slip() -> None:
    # z <- z_ss + (z - z_ss) exp(-sigma0 |u| dt / g(|u|)), z_ss = g u / (sigma0 |u|)
    lp = _layer_table()
    v, vt, z0, zt0 = 0.01, 0.006, 2e-4, -1e-4
    speed = math.hypot(v, vt)
    decay = math.exp(-LAYER['SIGMA0'] * speed * DT / _g(speed))
    _, _, a, at, e = ts.group_friction(v, vt, 1.0, z0, z0, zt0, zt0, lp, 0, DT)
    z_ss = _g(speed) * np.array([v, vt]) / (LAYER['SIGMA0'] * speed)
    expected = z_ss + (np.array([z0, zt0]) - z_ss) * decay
    assert a + e * z0 == pytest.approx(expected[0], rel=1e-12)
    assert at + e * zt0 == pytest.approx(expected[1], rel=1e-12)


def test_without_spin_the_update_is_the_1d_one_bit_for_bit() -> None:
    lp = _layer_table()
    rng = np.random.default_rng(5)
    for v in np.concatenate([[0.0, 1e-12, -1e-9], rng.normal(scale=0.02, size=200)]):
        w, s, s_prev = rng.uniform(0.1, 2.0), rng.normal(scale=5e-4), rng.normal(scale=5e-4)
        f, ft, a, at, e = ts.group_friction(float(v), 0.0, w, s, s_prev, 0.0, 0.0, lp, 0, DT)
        assert (f, a, e) == _group_friction_1d(float(v), w, s, s_prev, lp, DT)
        assert ft == 0.0 and at == 0.0


def test_the_lumped_truth_without_spin_is_the_1d_model() -> None:
    # with vt = zt = 0 the vector lumped III-B keeps zt at 0 (and the 1-D clamp)
    lp = _layer_table()
    z = zt = 0.0
    for k in range(3000):
        v = 0.02 * math.sin(2 * math.pi * k / 1000)
        z, zt, f, ft = ts.lumped_iii_b_step(z, zt, v, 0.0, DT, 0.05, lp, 5.0, 2.5e-3, 14.0)
        assert zt == 0.0 and ft == 0.0
        assert abs(z) <= LAYER['MU_S'] / LAYER['SIGMA0']


def _spin_run(spin: str = 'constant', **over: object):
    params = {**load_preset('porcine_tissue'), 'tissue.motion': False, 'profile.speed': 0.0127,
              'profile.depth': 0.04, 'profile.hold_time': 1.0, 'profile.spin': spin,
              'profile.spin_rate': SPIN, **over, 'seed': 4}
    sim = Simulator(params)
    rec = sim.run(record=True)
    assert rec is not None
    return sim, rec


def test_the_friction_torque_is_the_radius_times_the_tangential_friction() -> None:
    sim, rec = _spin_run(**QUIET)
    t = rec.truth
    r = 0.5 * sim.config.needle.outer_diameter
    assert r == R_18GA
    assert np.array_equal(t['friction_torque'], r * t['tangential_friction_force'])
    assert np.array_equal(rec.wrench[:, 5], t['friction_torque'])  # a quiet sensor
    assert t['friction_torque'].max() > 1e-4  # N m: the spinning shaft in 40 mm of tissue
    spinning = t['needle_spin_rate'] > 0.99 * SPIN
    assert spinning.sum() > 3000
    assert np.all(t['tangential_friction_force'][spinning & (t['contact_length'] > 0.01)] > 0)


def test_torque_z_carries_the_sensor_noise() -> None:
    sim, rec = _spin_run(**{'ft.bias_std': 0.0, 'ft.torque_resolution': 0.0})
    noise = rec.wrench[:, 5] - rec.truth['friction_torque']
    assert np.std(noise) == pytest.approx(sim.config.sensor.torque_noise_std, rel=0.05)


def test_the_spin_in_rigid_tissue_lowers_the_axial_friction_as_the_closed_form() -> None:
    # steady insertion (cutting) at 12.7 mm/s: the spinning run's axial friction over the
    # spin-free one is that of the steady-sliding closed form (the bristle relaxation length is
    # far below the contact length here), the cutting force unchanged
    _, still = _spin_run('none', **QUIET)
    sim, spun = _spin_run(**QUIET)
    lp = sim._arrays.layers
    v, vt = 0.0127, SPIN * R_18GA
    speed = math.hypot(v, vt)

    def g(s: float) -> float:
        return lp[0, ts.Layer.MU_C] + (lp[0, ts.Layer.MU_S] - lp[0, ts.Layer.MU_C]) * math.exp(
            -lp[0, ts.Layer.ALPHA] * s)

    s2 = lp[0, ts.Layer.SIGMA2]
    expected = (g(speed) * v / speed + s2 * v) / (g(v) + s2 * v)
    window = (still.truth['tip_depth'] > 0.02) & (still.truth['tip_depth'] < 0.035) & (
        still.truth['needle_velocity'] > 0.99 * v)
    ratio = spun.truth['friction_force'][window] / still.truth['friction_force'][window]
    assert window.sum() > 500
    assert np.median(ratio) == pytest.approx(expected, rel=0.01)
    # the same cutting force at the same crack depth (the servo's lag under the lower friction
    # puts the tip a few micrometres elsewhere at a given time)
    cut = window & (still.truth['cutting_force'] > 0) & (spun.truth['cutting_force'] > 0)
    same_depth = np.interp(spun.truth['max_depth'][cut], still.truth['max_depth'][cut],
                           still.truth['cutting_force'][cut])
    assert cut.sum() > 500
    assert spun.truth['cutting_force'][cut] == pytest.approx(same_depth, rel=1e-6)
    assert np.all(still.truth['tangential_friction_force'] == 0.0)
    assert np.all(still.truth['friction_torque'] == 0.0)


def test_the_lumped_truth_spins_too() -> None:
    base = {'tissue.friction_truth': 'lumped_iii_b', **QUIET}
    _, still = _spin_run('none', **base)
    _, spun = _spin_run(**base)
    inside = still.truth['contact_length'] > 0.02
    assert np.all(still.truth['tangential_friction_force'] == 0.0)
    assert spun.truth['friction_torque'][inside].mean() > 0.0
    moving = inside & (still.truth['needle_velocity'] > 0.01)
    assert spun.truth['friction_force'][moving].mean() < still.truth['friction_force'][
        moving].mean()


def test_truth_fields_follow_the_message_definition() -> None:
    fields = []
    for line in MSG.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if line:
            fields.append(line.split()[1])
    assert fields[0] == 'header'
    assert TRUTH_FIELDS[:len(fields) - 1] == tuple(fields[1:])
    assert tuple(fields[-3:]) == ('tangential_friction_force', 'friction_torque',
                                  'needle_spin_rate')


# ----------------------------------------------------------------------------- profiles
def _profile(**over: object):
    cfg = ProfileConfig(**{'name': 'insert_hold_retract', 'speed': 0.01, 'depth': 0.02,
                           'hold_time': 1.0, **over})
    return cfg, build_profile(cfg, dt=DT, thickness=0.12)


def test_linear_profile_does_not_spin() -> None:
    _, tr = _profile(spin='none')
    assert np.all(tr.rotation == 0.0)


def test_rotational_profile_spins_at_the_rate_over_the_motion() -> None:
    cfg, tr = _profile(spin='constant', spin_rate=SPIN)
    rate = np.diff(tr.rotation) / DT
    settle = int(round(cfg.settle_time / DT))
    end = int(round(cfg.end_time / DT))
    assert np.all(tr.rotation[:settle + 1] == 0.0)  # not before the insertion starts
    assert np.all(rate[-end:] == 0.0)  # nor in the end rest
    motion = rate[settle:-end]
    ramp = int(round(cfg.spin_ramp_time / DT))
    assert motion[ramp:-ramp] == pytest.approx(SPIN, rel=1e-12)
    assert np.all(np.diff(motion[:ramp]) > 0.0)  # ramps in
    expected_turn = SPIN * (motion.size - ramp) * DT  # linear ramps in and out
    assert tr.rotation[-1] == pytest.approx(expected_turn, rel=1e-3)
    depth_rate = np.diff(tr.depth) / DT
    assert np.all(depth_rate[:settle] == 0.0) and depth_rate[settle + 5] > 0.0


def test_oscillating_profile_swings_at_the_frequency() -> None:
    cfg, tr = _profile(spin='oscillating', spin_rate=SPIN, spin_frequency=2.5,
                       spin_ramp_time=0.0)
    settle = int(round(cfg.settle_time / DT))
    rate = np.diff(tr.rotation)[settle:settle + 1000] / DT
    t = np.arange(1, 1001) * DT
    assert rate == pytest.approx(SPIN * np.sin(2 * np.pi * 2.5 * t), abs=1e-9)
    amplitude = SPIN / (2 * np.pi * 2.5)
    assert tr.rotation.min() >= -1e-12 and tr.rotation.max() <= 2 * amplitude + 1e-9


def test_velocity_modulated_profile_takes_a_spin() -> None:
    cfg = ProfileConfig(name='velocity_modulated', travel=0.01, spin='constant',
                        spin_rate=-SPIN)
    tr = build_profile(cfg, dt=DT, thickness=0.12)
    assert tr.rotation[-1] < -0.9 * SPIN * (cfg.travel / cfg.v0)


@pytest.mark.parametrize(('params', 'words'), [
    ({'profile': 'identification', 'profile.spin': 'constant'},
     ['profile.spin=', 'constant', 'insert_hold_retract', 'identification']),
    ({'profile.spin': 'wobble'}, ['profile.spin=', 'wobble', 'oscillating']),
    ({'profile.spin_rate': 1000.0}, ['profile.spin_rate=', '1000', '[-100, 100]']),
    ({'profile.spin': 'constant', 'profile.spin_rate': 100.0, 'profile.hold_time': 100.0},
     ['needle_rotation', 'robot.position_min/max', 'profile.spin_rate']),
])
def test_bad_spin_parameters_raise_clear_errors(params: dict, words: list[str]) -> None:
    with pytest.raises(SimConfigError) as exc:
        Simulator(params)
    for word in words:
        assert word in str(exc.value)


def test_a_commanded_spin_drives_the_friction_torque() -> None:
    # the teleoperation set-point carries a spin (twist.angular.z): it turns the needle and
    # the tissue answers with the friction torque (the robot already in 30 mm of tissue)
    sim = Simulator({**load_preset('porcine_tissue'), 'profile': 'commanded',
                     'profile.start_depth': 0.03, 'tissue.motion': False, 'seed': 2})
    assert sim.commander is not None
    sim.run(500)
    for _ in range(20):  # a master sends set-points faster than the 0.1 s timeout
        assert sim.commander.velocity(0.0, SPIN, sim.time).message == ''
        rec = sim.run(50, record=True)
    assert rec is not None
    assert rec.truth['needle_spin_rate'][-1] == pytest.approx(SPIN, rel=0.02)
    assert rec.joint_positions[-1, ROTATION] > 1.0
    assert rec.truth['friction_torque'][-200:].mean() > 1e-4
    assert rec.wrench[-200:, 5].mean() == pytest.approx(
        rec.truth['friction_torque'][-200:].mean(), abs=1e-4)
