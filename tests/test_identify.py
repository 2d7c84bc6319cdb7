"""``identify`` end to end: reference bags -> FITTED -> predict, bad input, FITTED in the nodes.

The identification's acceptance: on the reference identification bag (distributed tissue)
identify -> predict on the prediction bags reproduces 002's finding (Model III-B predicts better
than Model II, and Model II is no better than Model I), the fitted Model III-B predicts within
25 % of the RMSE of the simulator's true lumped parameters, and with the simulator's lumped
Model III-B truth the fit recovers the true parameters.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_new_user import get_parameters

from needle_force_estimator import identify as ident
from needle_force_estimator.bag import BagReader, BagWriter, make_header, make_message, serialize
from needle_force_estimator.core import friction
from needle_force_estimator.core.friction_config import FrictionConfig
from needle_force_estimator.core.observer_config import ObserverConfig

from ros_harness import RosContext, RosProcess

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / 'bags'
BASE = BAGS / 'identify_base_paper_needle_a.yaml'
PKG = 'needle_force_estimator'


def run_tool(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess:
    return subprocess.run([shutil.which('ros2') or 'ros2', 'run', PKG, 'identify', *args,
                           '--quiet'], capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


@pytest.fixture(scope='module')
def fitted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('identify')
    result = run_tool(str(BAGS / 'identification_case1'), '--params-file', str(BASE),
                      '--output', str(out / 'fitted.yaml'), '--report', str(out / 'report'),
                      '--starts', '2')
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope='module')
def predicted(fitted: Path) -> dict:
    return _predict(fitted / 'fitted.yaml', fitted / 'predict')


def _predict(params: Path, report: Path, *models: str) -> dict:
    extra = [arg for m in models for arg in ('--model', m)]
    result = run_tool('--predict', str(BAGS / 'prediction_solid'), str(BAGS / 'prediction_dashed'),
                      '--params-file', str(params), '--report', str(report), *extra)
    assert result.returncode == 0, result.stderr
    return json.loads((report / 'rmse.json').read_text())


def test_identify_writes_the_parameter_file_and_the_report(fitted: Path):
    doc = yaml.safe_load((fitted / 'fitted.yaml').read_text())
    params = doc['/**/friction_estimator']['ros__parameters']
    assert params['model'] == 'III-B'
    # found by the fit, not taken from the BASE or a preset
    assert params['sigma0'] != FrictionConfig().sigma0
    for model in ('model_i', 'model_ii', 'model_iii_a', 'model_iii_b', 'karnopp'):
        assert f'/**/friction_estimator_{model}' in doc
    a1s, a2s = doc['/**/velocity_observer']['ros__parameters']['slow_gains']
    assert a2s == pytest.approx(a1s * a1s / 4.0)
    assert doc['/**/needle_pipeline']['ros__parameters']['friction.model'] == 'III-B'
    report = (fitted / 'report' / 'report.md').read_text()
    for needle in ('Table 5', 'per cycle: mean +- std', 'attenuation', 'Low range',
                   'How well the bags determine the parameters',
                   '| Model III-B | unit | near-optimal starts'):
        assert needle in report
    for png in ('loops', 'time', 'residuals'):
        assert (fitted / 'report' / f'{png}_identification_case1.png').stat().st_size > 10000
    table = json.loads((fitted / 'report' / 'rmse.json').read_text())
    total = {m: row['identification_case1']['total'] for m, row in table.items()}
    # 002 Table 5: the dynamic models beat the static ones on the identification data
    assert total['III-B'] < 0.5 * total['I'] and total['II'] < 0.5 * total['karnopp']


def test_identify_on_a_local_cluster_of_two_workers(fitted: Path, tmp_path: Path):
    """Bags read and fits run on Dask: the fit of one process; a bad bag left out by name."""
    folder = tmp_path / 'bags'
    folder.mkdir()
    (folder / 'identification_case1').symlink_to(BAGS / 'identification_case1')
    (folder / 'broken').mkdir()
    (folder / 'broken' / 'metadata.yaml').write_text('not: a bag\n')
    out = tmp_path / 'out'
    result = run_tool(str(folder), '--params-file', str(BASE), '--output',
                      str(out / 'fitted.yaml'), '--report', str(out / 'report'), '--starts', '2',
                      '--model', 'III-B', '--no-cycles', '--workers', '2')
    assert result.returncode == 0, result.stderr
    assert 'identify: broken:' in result.stderr and '(left out)' in result.stderr
    assert '1 left out: broken' in result.stdout
    section = '/**/friction_estimator'
    ours = yaml.safe_load((out / 'fitted.yaml').read_text())[section]['ros__parameters']
    theirs = yaml.safe_load((fitted / 'fitted.yaml').read_text())[section]['ros__parameters']
    lugre = [k for k, v in ours.items()  # the fixture fits Karnopp too
             if not k.startswith('karnopp') and isinstance(v, float)]
    assert {'sigma0', 'mu_c'} <= set(lugre)
    assert {k: ours[k] for k in lugre} == pytest.approx({k: theirs[k] for k in lugre}, rel=1e-9)


def test_prediction_reproduces_002s_finding(fitted: Path, predicted: dict):
    table = predicted
    for bag in ('prediction_solid', 'prediction_dashed'):
        iii_b, ii, i = (table[m][bag]['total'] for m in ('III-B', 'II', 'I'))
        assert iii_b < 0.5 * ii, bag
        assert ii >= 0.9 * i, bag  # Model II is no better than Model I
    assert (fitted / 'predict' / 'predict_prediction_solid.png').stat().st_size > 10000


def test_fitted_iii_b_predicts_within_25_percent_of_the_true_lumped_parameters(
        fitted: Path, predicted: dict, tmp_path: Path):
    # the simulator's own parameters (gellan_a_needle_a = 002 Table 4 case 1, lambda 5) as III-B
    doc = yaml.safe_load((fitted / 'fitted.yaml').read_text())
    sim = yaml.safe_load((ROOT / 'src/needle_robot_sim/config/gellan_a_needle_a.yaml')
                         .read_text())['/**/robot_sim']['ros__parameters']
    truth = {name: float(sim[f'tissue.{name}']) for name in
             ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha')}
    true_doc = {key: value for key, value in doc.items()
                if 'friction_estimator_' not in key and 'needle_pipeline' not in key}
    true_doc['/**/friction_estimator']['ros__parameters'].update(truth, **{'lambda': 5.0})
    (tmp_path / 'true.yaml').write_text(yaml.safe_dump(true_doc))
    true_table = _predict(tmp_path / 'true.yaml', tmp_path / 'true', 'III-B')
    fitted_table = predicted
    for bag in ('prediction_solid', 'prediction_dashed'):
        assert fitted_table['III-B'][bag]['total'] <= 1.25 * true_table['III-B'][bag]['total']


def test_fitted_file_loads_into_process_bag(fitted: Path, tmp_path: Path):
    result = subprocess.run([shutil.which('ros2') or 'ros2', 'run', PKG, 'process_bag',
                             str(BAGS / 'identification_case1'), str(tmp_path / 'out'),
                             '--params-file', str(fitted / 'fitted.yaml'), '--quiet'],
                            capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    with BagReader(tmp_path / 'out') as reader:
        assert reader.topics['/needle/friction'].count == 41500


@pytest.mark.parametrize(('executable', 'node', 'names', 'remap'), [
    ('friction_estimator', '/needle/friction_estimator', ['model', 'sigma0'], []),
    ('friction_estimator', '/needle/friction_estimator_model_ii', ['model', 'sigma0'],
     ['-r', '__node:=friction_estimator_model_ii']),
    ('needle_pipeline', '/needle/needle_pipeline', ['friction.model', 'friction.sigma0'], []),
])
def test_fitted_file_loads_into_the_nodes(ros: RosContext, fitted: Path, executable: str,
                                          node: str, names: list[str], remap: list[str]):
    doc = yaml.safe_load((fitted / 'fitted.yaml').read_text())
    section = 'friction_estimator_model_ii' if remap else 'friction_estimator'
    expected = doc[f'/**/{section}']['ros__parameters']
    with RosProcess(PKG, executable,
                    ros_args=[*remap, '--params-file', str(fitted / 'fitted.yaml')]) as proc:
        # the node's get_parameters service, asked again if a request is lost (a busy core:
        # the service was discovered and one request went unanswered for 30 s)
        values = get_parameters(ros, node, names)
        assert proc.returncode is None, proc.output()
    assert values[names[0]] == expected['model']
    assert values[names[1]] == pytest.approx(expected['sigma0'])


def _write_bag(path: Path, *, joint: bool = True, wrench: bool = True,
               moving: bool = True) -> Path:
    """A short bag: 1 kHz joint states and 200 Hz wrenches of a 0.5 Hz, 10 mm motion."""
    with BagWriter(path) as bag:
        topics = {}
        if joint:
            topics['joint'] = bag.add_topic('/needle/joint_states', 'sensor_msgs/msg/JointState')
        if wrench:
            topics['wrench'] = bag.add_topic('/needle/wrench', 'geometry_msgs/msg/WrenchStamped')
        for k in range(1, 4001):
            t_ns = k * 1_000_000
            q = 0.126 + (0.01 * np.sin(np.pi * k / 1000) if moving else 0.0)
            if joint:
                msg = make_message('sensor_msgs/msg/JointState',
                                         header=make_header(t_ns),
                                   name=['needle_insertion'], position=[q])
                bag.write(topics['joint'], t_ns,
                          serialize(msg, 'sensor_msgs/msg/JointState'))
            if wrench and k % 5 == 0:
                msg = make_message('geometry_msgs/msg/WrenchStamped',
                                         header=make_header(t_ns),
                                   wrench={'force': {'z': 0.1}})
                bag.write(topics['wrench'], t_ns,
                          serialize(msg, 'geometry_msgs/msg/WrenchStamped'))
    return path


@pytest.mark.parametrize('case', ['no_wrench', 'no_joint', 'still', 'one_way', 'no_mass',
                                  'missing', 'typo'])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path: Path, case: str):
    base = BASE
    bag = tmp_path / 'bag'
    if case == 'no_wrench':
        _write_bag(bag, wrench=False)
    elif case == 'no_joint':
        _write_bag(bag, joint=False)
    elif case == 'still':
        _write_bag(bag, moving=False)
    elif case == 'one_way':  # an insertion that cuts on and on, never backing off
        bag = BAGS / 'velocity_modulated'
    elif case in ('no_mass', 'typo'):
        _write_bag(bag)
        doc = yaml.safe_load(BASE.read_text())
        if case == 'no_mass':
            del doc['/**/cutting_estimator']
        else:
            doc['/**/friction_estimator']['ros__parameters']['sigma_0'] = 1.0
        base = tmp_path / 'base.yaml'
        base.write_text(yaml.safe_dump(doc))
    else:
        bag = tmp_path / 'nowhere'
    result = run_tool(str(bag), '--params-file', str(base), '--output',
                      str(tmp_path / 'out' / 'fitted.yaml'), '--report', str(tmp_path / 'rep'))
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith('identify: error:'), result.stderr
    expected = {'no_wrench': 'no wrench', 'no_joint': 'no joint states', 'still': 'no motion',
                'one_way': 'never reverses', 'no_mass': 'no needle mass', 'missing': 'no such bag',
                'typo': 'sigma_0=1.0: unknown parameter'}
    assert expected[case] in lines[0]
    assert not (tmp_path / 'out').exists() and not (tmp_path / 'rep').exists()


def test_identify_and_process_bag_leave_nothing_outside_their_outputs(tmp_path: Path):
    # Dask's worker scratch space (by default /tmp/dask-scratch-space) goes into a directory of
    # the run that is removed after it; process_bag writes its output bag only
    scratch = tmp_path / 'tmp'
    scratch.mkdir()
    env = {**os.environ, 'TMPDIR': str(scratch)}
    ros2 = shutil.which('ros2') or 'ros2'
    result = subprocess.run(
        [ros2, 'run', PKG, 'identify', str(BAGS / 'identification_case1'), '--params-file',
         str(BASE), '--output', str(tmp_path / 'out' / 'fitted.yaml'), '--report',
         str(tmp_path / 'out' / 'report'), '--model', 'II', '--no-cycles', '--starts', '1',
         '--workers', '2', '--quiet'], capture_output=True, text=True, timeout=600, env=env,
        stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    result = subprocess.run(
        [ros2, 'run', PKG, 'process_bag', str(BAGS / 'insert_25mm_s'),
         str(tmp_path / 'out' / 'processed'), '--quiet'], capture_output=True, text=True,
        timeout=600, env=env, stdin=subprocess.DEVNULL)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in scratch.iterdir()) == []
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == [
        'fitted.yaml', 'processed', 'report']


def test_a_bag_whose_tip_cuts_is_scored_where_it_is_free(tmp_path: Path):
    # prediction_solid's first stroke cuts fresh Gellan: no flag needed, identify scores the
    # samples with the tip behind its deepest point and says so
    result = run_tool(str(BAGS / 'prediction_solid'), '--params-file', str(BASE), '--output',
                      str(tmp_path / 'fitted.yaml'), '--report', str(tmp_path / 'rep'),
                      '--model', 'II', '--no-cycles', '--starts', '1')
    assert result.returncode == 0, result.stderr
    assert ('prediction_solid: the tip cuts fresh tissue or the shaft leaves it: scored where '
            'the tip is behind its deepest point (as --tip-free)') in result.stderr


def test_lumped_iii_b_truth_is_recovered():
    """The simulator's lumped Model III-B truth: the fit finds its parameters from 50 % off.

    Ideal encoder and rigid tissue, so that what drives the truth (the servo's needle velocity)
    is what the observer can see; the F/T noise and bias are the sensor model's. A 120 mm slab
    and a +-50 mm stroke (contact 10..110 mm, up to 25 mm/s) separate mu_c from sigma2. lambda
    only enters through ``beta(L) v z``, a few per cent of the bristle rate at the shortest
    contacts, so the servo's velocity ripple (~0.14 mm/s std, which drives the truth but reaches
    no encoder-based estimate) decides it: -4.6 % with this seed, -36 % with seed 4; it gets a
    wide bound here (the unit test recovers it within 5 % from the exact model).
    """
    from needle_robot_sim.simulator import Simulator, load_preset

    truth = {'sigma0': 1203.0, 'sigma1': 374.0, 'sigma2': 14.0, 'mu_s': 0.788, 'mu_c': 0.2,
             'alpha': 300.0, 'lambda': 2.5}
    preset = ROOT / 'src/needle_robot_sim/config/gellan_a_needle_a.yaml'
    params = {**load_preset(preset), 'seed': 3, 'needle.mass': 0.013128,
              'tissue.friction_truth': 'lumped_iii_b', 'tissue.lumped_lambda': truth['lambda'],
              'tissue.mu_c': truth['mu_c'], 'tissue.alpha': truth['alpha'],
              'tissue.thickness': 0.12, 'tissue.motion': False, 'tissue.cutting_et': 0.0,
              'encoder.resolution': [0.0] * 5, 'profile': 'prediction',
              'profile.start_depth': 0.06, 'profile.amplitude': 0.05,
              'profile.frequency': 0.05, 'profile.cycles': 2.0}
    sim = Simulator(params)
    rec = sim.run(record=True)
    # the option's truth is the estimators' own Model III-B: same force from the same motion
    own = friction.run(rec.time, rec.truth['relative_velocity'], rec.truth['contact_length'],
                       FrictionConfig(model='III-B', contact_mode='tracked', **{
                           name: value for name, value in truth.items() if name != 'lambda'},
                           shape_exponent=truth['lambda']))
    np.testing.assert_allclose(own.force, rec.truth['friction_force'], atol=1e-9)
    due = np.flatnonzero((np.arange(rec.time.size) + 1) % sim.config.wrench_decimation == 0)
    base = FrictionConfig(contact_mode='tracked', entry_position=0.0, tissue_thickness=0.12,
                          velocity_source='slow')
    recording = ident.make_recording(
        'lumped', rec.time, rec.joint_positions[:, 2], rec.time[due], rec.wrench[due, 2],
        observer_config=ObserverConfig(fast_gains=(100.0, 2500.0),
                                       slow_gains=(1000.0, 250000.0)),
        friction_config=base, mass=0.013128)
    start = {name: value * (1.5 if k % 2 else 0.5)
             for k, (name, value) in enumerate(truth.items())}
    start['mu_s'] = 1.5 * truth['mu_s']
    segment = [(recording, np.ones(recording.size, dtype=bool))]
    fit = ident.fit_model(segment, 'III-B', base, starts=[start])
    for name, value in truth.items():
        rel = 0.5 if name == 'lambda' else 0.05
        assert fit.values[name] == pytest.approx(value, rel=rel), name
    true_error = ident.simulate(recording, ident.model_config(base, 'III-B', truth)) \
        - recording.measured_friction
    assert fit.rmse <= float(np.sqrt(np.mean(true_error**2)))
