from __future__ import annotations

import math

import numpy as np
import pytest

from needle_robot_sim import tissue as ts
from needle_robot_sim.simulator import (
    JOINT_NAMES,
    PRESET_NAMES,
    TRUTH_FIELDS,
    SimConfig,
    SimConfigError,
    Simulator,
    load_preset,
    parameter_names,
)

QUIET = {'ft.force_noise_std': 0.0, 'ft.torque_noise_std': 0.0, 'ft.bias_std': 0.0,
         'ft.force_resolution': 0.0, 'ft.torque_resolution': 0.0}
MSG_FIELDS = ('tip_depth', 'needle_velocity', 'needle_acceleration', 'tissue_velocity',
              'relative_velocity', 'contact_length', 'friction_force', 'cutting_force',
              'puncture_force', 'interaction_force', 'inertial_force', 'phase', 'max_depth',
              'layer', 'saturated', 'tangential_friction_force', 'friction_torque',
              'needle_spin_rate')
GELLAN_A = dict(sigma0=1203.0, sigma1=374.0, sigma2=14.0, mu_s=0.788, mu_c=0.033, alpha=88.0)


def slab(**extra):
    """Needle through a 76 mm slab, uniform unit load, rigid tissue (Model I conditions)."""
    p = {f'tissue.{k}': v for k, v in GELLAN_A.items()}
    p.update({'tissue.thickness': 0.076, 'tissue.reference_length': 0.076,
              'tissue.load_profile': 'uniform', 'tissue.motion': False,
              'profile': 'velocity_modulated', 'profile.start_depth': 0.081,
              'profile.settle_time': 0.0, 'profile.end_time': 0.001})
    p.update(extra)
    return p


def test_truth_fields_cover_message():
    assert TRUTH_FIELDS[:len(MSG_FIELDS)] == MSG_FIELDS
    sim = Simulator({'profile': 'insert_hold_retract', 'profile.hold_time': 0.1})
    sim.step()
    d = sim.truth.as_dict()
    assert set(MSG_FIELDS) <= set(d)
    assert isinstance(sim.truth.phase, int) and isinstance(sim.truth.saturated, bool)
    assert sim.joint_positions.shape == (5,) and sim.wrench.shape == (6,)
    assert len(JOINT_NAMES) == 5


@pytest.mark.parametrize('v0', [0.002, 0.01, -0.005])
def test_steady_sliding_equals_model_i(v0):
    p = slab(**{'profile.v0': abs(v0), 'profile.modulation_amplitude': 0.0,
                'profile.travel': 0.02, 'profile.acceleration': 1.0})
    if v0 < 0:
        p['profile.start_depth'] = 0.13
        p['profile.v0'] = abs(v0)
    sim = Simulator(p)
    if v0 < 0:  # reverse the command: retract at constant speed
        cmd = sim._arrays.commands  # columns: joint positions 0-4, velocities 5-9
        cmd[:, 2] = 2 * cmd[0, 2] - cmd[:, 2]
        cmd[:, 7] *= -1
    rec = sim.run(record=True)
    t = rec.truth
    late = rec.time > 0.6 * sim.duration
    expected = ts.model_i_friction(v0, normal_load=1.0, contact_length=0.076, sigma0=1203.0,
                                   sigma2=14.0, mu_s=0.788, mu_c=0.033, alpha=88.0)
    f = t['friction_force'][late].mean()
    assert f == pytest.approx(float(expected), rel=5e-3)
    assert t['contact_length'][late].mean() == pytest.approx(0.076, rel=1e-9)
    assert np.all(t['cutting_force'] == 0.0)


def test_deep_cutting_tends_to_eq32():
    params = {**load_preset('porcine_tissue'), **QUIET}
    sim = Simulator(params)
    rec = sim.run(record=True)
    t = rec.truth
    limit = ts.cutting_force_deep_limit(bevel_angle=math.radians(20), e_t=2400.0, e_r=55.7)
    assert limit == pytest.approx(0.911, abs=0.002)
    cut = (t['phase'] == 2) & (t['max_depth'] > 0.05)
    assert cut.sum() > 1000
    np.testing.assert_allclose(t['cutting_force'][cut], limit, rtol=5e-3)
    # no cutting once the deepest point is reached (hold, then retraction along the track)
    after = rec.time > rec.time[np.argmax(t['max_depth'])] + 0.5
    assert np.all(t['cutting_force'][after] == 0.0)
    assert t['puncture_count'][-1] == 2  # surface and the layer at 82 mm


def test_puncture_at_configured_force_and_sls_shape():
    params = {**load_preset('porcine_tissue'), **QUIET, 'tissue.motion': False,
              'tissue.puncture_force': [1.0, 1.0]}
    rec = Simulator(params).run(record=True)
    t = rec.truth
    first = int(np.argmax(t['puncture_event'] > 0))
    before = t['puncture_force'][first - 1]
    assert before == pytest.approx(1.0, abs=0.01)
    assert t['puncture_force'][first] == 0.0
    # deformation phase follows the SLS closed form for the real (servo) motion start
    defo = np.where(t['phase'][:first] == 1)[0]
    t0 = rec.time[defo[0]] - t['tip_depth'][defo[0]] / 0.005
    tt = rec.time[defo[-1]] - t0
    f_cf = ts.sls_force_constant_velocity(tt, velocity=0.005, mu1=34.3, mu2=55.7, eta=66.5)
    assert t['puncture_force'][defo[-1]] == pytest.approx(float(f_cf), rel=0.03)


def test_relaxation_follows_sls_time_constant():
    params = {**load_preset('porcine_tissue'), **QUIET, 'tissue.motion': False,
              'profile.hold_time': 8.0, 'profile.depth': 0.06}
    rec = Simulator(params).run(record=True)
    t = rec.truth
    last_cut = np.where(t['phase'] == 2)[0][-1]  # the servo settles: last advance of the tip
    f_stop = t['cutting_force'][last_cut]  # tip-zone force when the tip stopped
    assert f_stop > 0.8
    seg = np.arange(last_cut + 1, last_cut + 7001)
    assert np.all(t['phase'][seg] == 5)
    tt = rec.time[seg] - rec.time[seg[0] - 1]
    f = t['puncture_force'][seg]
    expected = ts.sls_relaxation(tt, initial_force=f_stop, mu1=34.3, mu2=55.7, eta=66.5)
    # the tip zone's deflection follows the material at the tip: the held servo's dither of a
    # few micrometres moves it by (mu1 + mu2) * dx, well below a millinewton
    np.testing.assert_allclose(f, expected, rtol=0, atol=1e-3)
    # 003 eq. 2-4 shape A exp(-b t) + C: b = mu1/eta = 1/1.9388 s (004 Table I tau1)
    b = math.log((f[100] - f_stop * 55.7 / 90.0) / (f[3100] - f_stop * 55.7 / 90.0)) / (
        tt[3100] - tt[100])
    assert b == pytest.approx(1 / 1.9388, rel=5e-3)
    # the pre-sliding friction can only creep down during the hold (servo dither: LuGre drift)
    ff = t['friction_force'][seg]
    assert 0.0 < ff[-1] <= ff[0]


def test_modulated_insertion_lowers_mean_friction():
    f_mod = 2.0
    a = 0.010 / (2 * math.pi * f_mod)  # a*w = 10 mm/s >> v0 = 1 mm/s
    base = {'profile.v0': 0.001, 'profile.travel': 0.006, 'profile.acceleration': 1.0}
    mod = Simulator(slab(**base, **{'profile.modulation_amplitude': a,
                                     'profile.modulation_frequency': f_mod})).run(record=True)
    const = Simulator(slab(**base, **{'profile.modulation_amplitude': 0.0})).run(record=True)
    sel = (mod.time > 1.0) & (mod.time <= 5.0)  # whole periods
    mean_mod = mod.truth['friction_force'][sel].mean()
    mean_const = const.truth['friction_force'][sel].mean()
    predicted = ts.modulated_mean_friction(0.001, a, 2 * math.pi * f_mod, normal_load=1.0,
                                           mu_s=0.788, mu_c=0.033, alpha=88.0, sigma2=14.0)
    limit = ts.modulated_mean_friction_closed_form(0.001, a, 2 * math.pi * f_mod,
                                                   normal_load=1.0, mu_s=0.788, mu_c=0.033,
                                                   alpha=88.0, sigma2=14.0)
    assert mean_mod < 0.5 * mean_const
    assert mean_mod == pytest.approx(predicted, rel=0.25, abs=0.01)
    assert predicted < mean_const and limit < mean_const


def _lag(preset):
    p = {**load_preset(preset), 'profile': 'identification', 'profile.frequency': 0.1,
         'profile.amplitude': 0.025, 'profile.cycles': 3.0}
    rec = Simulator(p).run(record=True)
    sel = (rec.time > 10.5) & (rec.time <= 30.5)
    w = 2 * np.pi * 0.1
    ph = [np.angle(np.sum(rec.truth[k][sel] * np.exp(-1j * w * rec.time[sel])))
          for k in ('needle_velocity', 'relative_velocity')]
    return (math.degrees(ph[0] - ph[1]) + 180) % 360 - 180


def test_tissue_motion_phase_lag():
    gel = _lag('gelatin_5pct')
    gellan = _lag('gellan_a_needle_a')
    assert 7.0 < gel < 16.0  # 001: ~12 deg at 0.1 Hz in 5 % gelatin
    assert 0.0 < gellan < 5.0  # stiff phantom: a few degrees at most
    assert _lag('beef_liver') > gel


def test_force_z_is_interaction_plus_inertia():
    params = {**load_preset('porcine_liver'), **QUIET, 'profile.speed': 0.0127,
              'profile.hold_time': 1.0}
    sim = Simulator(params)
    fz, fint, fin = [], [], []
    while not sim.done:
        sim.step()
        if sim.wrench_due:
            fz.append(sim.wrench[2])
            fint.append(sim.truth.interaction_force)
            fin.append(sim.truth.inertial_force)
            tr = sim.truth
            assert tr.interaction_force == pytest.approx(
                tr.friction_force + tr.cutting_force + tr.puncture_force, abs=1e-12)
    np.testing.assert_allclose(fz, np.add(fint, fin), atol=1e-12)
    assert max(abs(x) for x in fin) > 0.0
    assert max(fint) > 0.5


def test_sensor_noise_quantization_and_saturation():
    params = {**load_preset('porcine_tissue'), 'ft.force_range': 1.0}
    rec = Simulator(params).run(record=True)
    fz = rec.wrench[:, 2]
    np.testing.assert_allclose(fz * 512, np.round(fz * 512), atol=1e-9)
    assert np.all(np.abs(fz) <= 1.0 + 1e-12)
    sat = rec.truth['saturated'] > 0
    assert sat.any() and np.all(np.abs(rec.truth['force_z_true'][sat]) > 0.9)
    err = fz - rec.truth['force_z_true']
    assert 1e-3 < np.std(err[~sat]) < 0.05


def test_seed_determinism_bit_identical():
    p = {**load_preset('gelatin_5pct'), 'profile.cycles': 1.0, 'seed': 7}
    a = Simulator(p).run(record=True)
    b = Simulator(p).run(record=True)
    for x, y in zip(a[:5], b[:5], strict=True):
        assert np.array_equal(x, y)
    c = Simulator({**p, 'seed': 8}).run(record=True)
    assert not np.array_equal(a.wrench, c.wrench)
    # step() and run() give the same outputs
    s = Simulator(p)
    for _ in range(1234):
        s.step()
    r = Simulator(p)
    r.run(1234)
    assert np.array_equal(s._out, r._out)


def test_encoders_quantized_and_motion_differs_from_command():
    sim = Simulator({'profile': 'insert_hold_retract', 'profile.hold_time': 0.5})
    rec = sim.run(record=True)
    q = rec.joint_positions[:, 2]
    np.testing.assert_allclose(q / 2.5e-7, np.round(q / 2.5e-7), atol=1e-6)
    err = rec.truth['tip_depth'] - rec.truth['commanded_depth']
    assert 0.0 < np.abs(err).max() < 1e-3


def test_existing_track_has_no_cutting():
    p = {**load_preset('gellan_a_needle_b'), 'profile': 'prediction', 'profile.cycles': 2.0,
         **QUIET}
    rec = Simulator(p).run(record=True)
    t = rec.truth
    cut = t['cutting_force'] > 0
    assert cut.any()
    assert np.all(t['tip_depth'][cut] > 0.038 - 1e-3)
    period = 1 / 0.08
    second = rec.time > 0.5 + period + 1.0
    assert not cut[second & (t['tip_depth'] < t['max_depth'] - 1e-3)].any()


@pytest.mark.parametrize('name', PRESET_NAMES)
def test_presets_run_stably(name):
    params = load_preset(name)
    cfg = SimConfig.from_parameters(params)
    sim = Simulator(cfg)
    rec = sim.run(min(sim.n_steps, 30000), record=True)
    assert np.isfinite(rec.wrench).all() and np.isfinite(rec.truth['interaction_force']).all()
    assert np.abs(rec.truth['interaction_force']).max() < 5.0
    assert np.abs(rec.truth['tissue_velocity']).max() < 0.05


def test_nested_yaml_and_flat_keys_equivalent():
    flat = load_preset('porcine_tissue')
    nested = {'robot_sim': {'ros__parameters': {'tissue': {'sigma0': flat['tissue.sigma0']},
                                                'profile': {'name': 'insert_hold_retract'}}}}
    a = SimConfig.from_parameters(nested)
    assert a.tissue.sigma0 == (flat['tissue.sigma0'],)
    assert a.profile.name == 'insert_hold_retract'
    cfg = SimConfig.from_parameters(flat)
    assert SimConfig.from_parameters(cfg.to_parameters()) == cfg
    assert 'tissue.sigma0' in parameter_names() and 'profile' in parameter_names()


def _profile_params(name, tmp_path):
    base = {'profile': name, 'tissue.thickness': 0.076}
    if name == 'identification':
        base.update({'profile.frequency': 0.2, 'profile.cycles': 1.0})
    elif name == 'prediction':
        base.update({'profile.frequency': 0.2, 'profile.cycles': 1.0,
                     'profile.sequence': 'dashed'})
    elif name == 'insert_hold_retract':
        base.update({'profile.speed': 0.0254, 'profile.depth': 0.05, 'profile.hold_time': 1.0})
    elif name == 'stop_and_rotate':
        base.update({'profile.speed': 0.01, 'profile.step_depth': 0.02, 'profile.steps': 2})
    elif name == 'velocity_modulated':
        base.update({'profile.v0': 0.01, 'profile.travel': 0.03})
    elif name == 'waypoints':
        f = tmp_path / 'wp.csv'
        f.write_text('time,insertion,rotation\n0,-0.005,0\n2,0.02,0\n3,0.02,3.14\n5,0.0,3.14\n')
        base.update({'profile.file': str(f), 'profile.interpolation': 'pchip'})
    return base


@pytest.mark.parametrize('name', ['identification', 'prediction', 'insert_hold_retract',
                                  'stop_and_rotate', 'velocity_modulated', 'waypoints'])
def test_each_profile_runs_to_end(name, tmp_path):
    sim = Simulator(_profile_params(name, tmp_path))
    assert 0 < sim.duration < 200
    rec = sim.run(record=True)
    assert sim.done
    for arr in (rec.joint_positions, rec.wrench, rec.tip_position, rec.tip_quaternion):
        assert np.isfinite(arr).all()
    for k in MSG_FIELDS:
        assert np.isfinite(rec.truth[k]).all()
    if name == 'stop_and_rotate':
        assert rec.joint_positions[-1, 3] == pytest.approx(2 * math.pi, abs=1e-3)
        assert (rec.truth['phase'] == 5).any()


def test_waypoints_yaml(tmp_path):
    f = tmp_path / 'wp.yaml'
    f.write_text('waypoints:\n  - {time: 0.0, insertion: 0.0}\n'
                 '  - {time: 1.0, insertion: 0.01, rotation: 0.5}\n')
    sim = Simulator({'profile': 'waypoints', 'profile.file': str(f)})
    sim.run()
    assert sim.joint_positions[2] == pytest.approx(0.01, abs=1e-4)


@pytest.mark.parametrize('params, words', [
    ({'elements': 50}, ['elements=', '50', '200']),
    ({'tissue.sigma0': -1.0}, ['tissue.sigma0=', '-1.0']),
    ({'profile': 'zigzag'}, ['profile=', 'zigzag', 'identification']),
    ({'needle.mass': 'heavy'}, ['needle.mass=', 'heavy']),
    ({'tissue.mu_c': 2.0}, ['tissue.mu_c=', '2']),
    ({'tissue.layer_depths': [0.0, 0.05], 'tissue.sigma0': [1.0, 2.0, 3.0]},
     ['tissue.sigma0=', 'one per layer']),
    ({'tissue.layer_depths': [0.01]}, ['tissue.layer_depths=', 'surface']),
    ({'profile': 'waypoints'}, ['profile.file=']),
    ({'tissue.sigmaO': 1.0}, ['unknown', 'tissue.sigmaO']),
    ({'robot.kp': [1.0, 2.0]}, ['robot.kp=', '5 values']),
])
def test_bad_config_raises_clear_error(params, words):
    with pytest.raises(SimConfigError) as exc:
        Simulator(params)
    for w in words:
        assert w in str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_unknown_preset_and_missing_file():
    with pytest.raises(SimConfigError, match='preset'):
        load_preset('no_such_tissue')
    with pytest.raises(SimConfigError, match='profile.file'):
        Simulator({'profile': 'waypoints', 'profile.file': '/nonexistent.csv'})


def test_kernel_layouts_name_every_slot():
    from numba.core.caching import NullCache

    from needle_robot_sim import sim_arrays as sk
    from needle_robot_sim.sim_kernel import run_block
    names = tuple(member.name.lower() for member in sk.Out)
    assert names[sk.JOINTS] == JOINT_NAMES
    assert names[sk.TRUTH] == TRUTH_FIELDS
    assert (sk.WRENCH.stop - sk.WRENCH.start, sk.TIP_POSITION.stop - sk.TIP_POSITION.start,
            sk.QUATERNION.stop - sk.QUATERNION.start) == (6, 3, 4)
    sim = Simulator({'tissue.layer_depths': [0.0, 0.03], 'tissue.bodies': 3})
    arrays = sim._arrays
    assert arrays.params.shape == (len(sk.Param),) and arrays.state.shape == (len(sk.State),)
    assert arrays.bodies.shape == (len(sk.Body), 3)
    assert arrays.elements.shape == (len(sk.Element), sim.config.elements)
    assert arrays.groups.shape == (3 * 2, len(ts.Group))
    assert tuple(arrays.params[sk.Param.RCM_X:sk.Param.RCM_Z + 1]) == sim.config.rcm_position
    assert arrays.params[sk.Param.NEEDLE_MASS] == sim.config.needle.mass
    assert sim.tip_pose.quaternion[3] == 1.0  # identity before the first step
    assert not isinstance(run_block._cache, NullCache)  # cached: later processes load it
