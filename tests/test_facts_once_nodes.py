"""One physical fact, one place: the tissue surface, the tissue thickness and the needle mass.

A parameter file that gives each fact once runs ``process_bag``, ``needle_pipeline`` and the
separate nodes with the F/T tare done before contact and the contact tracked from the surface;
a recording with a 0.25 N F/T offset then gives the tip force of the same recording without it.
Every warning about what the values mean together has its test here.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from needle_force_estimator import bag as bagio

from ros_harness import ROOT, RosContext, RosProcess

EST = 'needle_force_estimator'
BAGS = ROOT / 'bags'
#: The reference insertion's tissue surface moved to 20 mm (needle from 15 mm, at rest 1 s).
SURFACE = 0.02
OFFSET = 0.25  # N, the F/T sensor's offset nobody tared away
LIVER = ROOT / 'src/needle_force_estimator/config/porcine_liver.yaml'


def facts_once(path: Path) -> Path:
    """A file for "my robot": mass, surface and thickness once (/**), the fitted friction."""
    fitted = yaml.safe_load(LIVER.read_text())['/**/friction_estimator']['ros__parameters']
    friction = {key: fitted[key] for key in (
        'model', 'sigma0', 'sigma1', 'sigma2', 'mu_c', 'mu_s', 'alpha', 'lambda', 'ramp_width',
        'reference_length', 'tissue', 'tissue_stiffness', 'tissue_damping')}
    path.write_text(yaml.safe_dump({
        '/**': {'ros__parameters': {'mass': 0.044058, 'entry_position': SURFACE,
                                    'tissue_thickness': 0.12}},
        '/**/friction_estimator': {'ros__parameters': friction}}, sort_keys=False))
    return path


def shifted_bag(out: Path, *, offset: float) -> Path:
    """insert_12mm_s with every joint position + SURFACE and force.z + ``offset`` [N].

    The insertion position of the surface becomes SURFACE (the truth's tip depth and forces
    stay what they are), and the F/T sensor reads ``offset`` more than the force on it.
    """
    with bagio.BagReader(BAGS / 'insert_12mm_s') as reader, bagio.BagWriter(out) as writer:
        handles = {name: writer.add_topic(name, info.typename, qos=info.qos,
                                          msgdef=info.msgdef)
                   for name, info in reader.topics.items()}
        decoders = {'/needle/joint_states': reader.decoder('sensor_msgs/msg/JointState'),
                    '/needle/wrench': reader.decoder('geometry_msgs/msg/WrenchStamped')}
        for message in reader.messages():
            data = message.data
            if message.topic in decoders:
                msg = decoders[message.topic](data)
                if message.topic == '/needle/wrench':
                    msg.wrench.force.z += offset
                else:
                    msg.position = np.asarray(msg.position) + SURFACE
                data = bagio.serialize(msg, message.typename)
            writer.write(handles[message.topic], message.timestamp_ns, data)
    return out


def process(bag: Path, out: Path, *files: Path) -> subprocess.CompletedProcess[str]:
    args = [shutil.which('ros2') or 'ros2', 'run', EST, 'process_bag', str(bag), str(out)]
    for file in files:
        args += ['--params-file', str(file)]
    return subprocess.run(args, capture_output=True, text=True, timeout=300,
                          stdin=subprocess.DEVNULL)


def tip_rmse(summary: str) -> tuple[float, float]:
    """The tip force RMSE [mN] of process_bag's summary: all samples, in the tissue."""
    match = re.search(r'tip force ([0-9.]+) mN, ([0-9.]+) mN in the tissue', summary)
    assert match, summary
    return float(match.group(1)), float(match.group(2))


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp('facts')
    return {'clean': shifted_bag(root / 'clean', offset=0.0),
            'offset': shifted_bag(root / 'offset', offset=OFFSET)}


def test_process_bag_facts_once_tares_and_tracks(bags: dict[str, Path],
                                                  tmp_path: Path) -> None:
    params = facts_once(tmp_path / 'robot.yaml')
    results = {}
    for name, bag in bags.items():
        result = process(bag, tmp_path / f'out_{name}', params)
        assert result.returncode == 0, result.stderr
        start = next(line for line in result.stderr.splitlines()
                     if line.startswith('process_bag: friction.model='))
        for given in ('friction.contact_mode=tracked*', f'friction.entry_position={SURFACE:g}*',
                      'friction.tissue_thickness=0.12*', f'cutting.entry_position={SURFACE:g}*',
                      'cutting.mass=0.044058*'):
            assert given in start, start
        assert 'built-in ones of a Gellan' not in result.stderr, result.stderr
        assert 'F/T tare done before contact' in result.stdout, result.stdout
        assert 'against /needle/sim/truth (RMSE)' in result.stdout, result.stdout
        meta = yaml.safe_load((tmp_path / f'out_{name}' / 'metadata.yaml').read_text())
        custom = meta['rosbag2_bagfile_information']['custom_data']
        assert custom['needle_force_estimator.truth_rmse'].startswith('against'), custom
        assert custom['needle_force_estimator.tare'].startswith('F/T tare done'), custom
        results[name] = tip_rmse(result.stdout)
    # the offset is tared away (before the tare completes, the mean of its samples so far):
    # the same tip force within 1.2x, over all samples and in the tissue (CPU rounding aside)
    (clean_all, clean_in), (offset_all, offset_in) = results['clean'], results['offset']
    assert offset_all <= 1.2 * clean_all and offset_in <= 1.2 * clean_in, results
    assert clean_all < 60.0, results


def test_the_surface_given_to_the_friction_alone_reaches_the_cutting(
        bags: dict[str, Path], tmp_path: Path) -> None:
    # the natural guess: the surface in the friction section only; the cutting stage takes it
    # (before, it kept 0: the tip "inside" from the first sample, the offset never tared)
    params = tmp_path / 'friction_only.yaml'
    params.write_text('/**/friction_estimator:\n  ros__parameters:\n'
                      f'    entry_position: {SURFACE}\n'
                      '/**/cutting_estimator:\n  ros__parameters:\n    mass: 0.044058\n')
    result = process(bags['offset'], tmp_path / 'out', LIVER, params)
    assert result.returncode == 0, result.stderr
    assert f'cutting.entry_position={SURFACE:g}*' in result.stderr, result.stderr
    assert 'F/T tare done before contact' in result.stdout, result.stdout
    assert 'never completed' not in result.stderr


def test_a_tare_that_never_completed_is_said(bags: dict[str, Path], tmp_path: Path) -> None:
    # the needle starts at 15 mm: with the surface given at 10 mm it is inside from the start
    params = tmp_path / 'inside.yaml'
    params.write_text('/**:\n  ros__parameters:\n    entry_position: 0.01\n')
    result = process(bags['offset'], tmp_path / 'out', LIVER, params)
    assert result.returncode == 0, result.stderr
    assert 'process_bag: warning: the F/T tare never completed before contact' in \
        result.stderr, result.stderr
    # said at start-up too, before the run: the tip is inside from the first sample
    start = result.stderr.index('process_bag: warning: the tip is at or past the tissue '
                                'surface from the first sample (insertion position 0.015 m, '
                                'entry_position=0.01 m)')
    assert start < result.stderr.index('chunks     done'), result.stderr
    assert 'the F/T tare never completed before contact' in result.stdout, result.stdout
    meta = yaml.safe_load((tmp_path / 'out' / 'metadata.yaml').read_text())
    assert 'never completed' in meta['rosbag2_bagfile_information']['custom_data'][
        'needle_force_estimator.tare']


def test_two_values_of_one_surface_are_refused(tmp_path: Path) -> None:
    params = tmp_path / 'two.yaml'
    params.write_text('/**/friction_estimator:\n  ros__parameters:\n    entry_position: 0.02\n'
                      '/**/cutting_estimator:\n  ros__parameters:\n    entry_position: 0.0\n')
    result = process(BAGS / 'insert_25mm_s', tmp_path / 'out', params)
    assert result.returncode == 2, result.stderr
    assert ('friction.entry_position=0.02 but cutting.entry_position=0: one fact of the '
            'set-up, one value') in result.stderr, result.stderr
    assert not (tmp_path / 'out').exists()
    for executable in ('needle_pipeline', 'friction_estimator', 'cutting_estimator'):
        run = subprocess.run([shutil.which('ros2') or 'ros2', 'run', EST, executable,
                              '--ros-args', '--params-file', str(params)],
                             capture_output=True, text=True, timeout=90,
                             stdin=subprocess.DEVNULL)
        assert run.returncode == 2, (executable, run.stdout, run.stderr)
        assert 'one fact of the set-up, one value' in run.stderr, (executable, run.stderr)


def test_no_parameter_file_prints_the_configuration_and_warns_gellan(tmp_path: Path) -> None:
    result = process(BAGS / 'insert_25mm_s', tmp_path / 'out')
    assert result.returncode == 0, result.stderr
    start = next(line for line in result.stderr.splitlines()
                 if line.startswith('process_bag: friction.model=III-B'))
    assert '(no parameter file: the defaults)' in start and '*' not in start, start
    assert ('process_bag: warning: the friction values are the built-in ones of a Gellan '
            'phantom') in result.stderr and 'identify' in result.stderr, result.stderr
    # not a terminal: one line per stage, no bar
    assert '[#' not in result.stderr and 'chunks     done' in result.stderr, result.stderr


def test_a_thickness_the_fixed_mode_ignores_is_a_warning(tmp_path: Path) -> None:
    params = tmp_path / 'thickness.yaml'
    params.write_text('/**/friction_estimator:\n  ros__parameters:\n    tissue_thickness: 0.1\n'
                      '    sigma0: 1048.0\n')
    result = process(BAGS / 'insert_25mm_s', tmp_path / 'out', params)
    assert result.returncode == 0, result.stderr
    assert ('warning: friction.tissue_thickness=0.1 is not used: contact_mode fixed takes '
            'contact_length; give entry_position') in result.stderr, result.stderr
    fixed = tmp_path / 'fixed.yaml'
    fixed.write_text('/**/friction_estimator:\n  ros__parameters:\n    contact_mode: fixed\n'
                     '    entry_position: 0.0\n    sigma0: 1048.0\n')
    result = process(BAGS / 'insert_25mm_s', tmp_path / 'out2', fixed)
    assert result.returncode == 0, result.stderr
    assert 'warning: friction.entry_position=0 is not used by the friction' in result.stderr


@pytest.mark.parametrize('executable', ['needle_pipeline', 'friction_estimator',
                                        'cutting_estimator'])
def test_live_nodes_take_the_facts_once(ros: RosContext, tmp_path: Path,
                                        executable: str) -> None:
    params = facts_once(tmp_path / 'robot.yaml')
    with RosProcess(EST, executable, ros_args=['--params-file', str(params)]) as proc:
        assert ros.spin_until(lambda: f'{executable}: ' in proc.output()
                              or proc.returncode is not None, 60.0), proc.output()
        out = proc.output()
    assert proc.returncode in (None, 0), out
    if executable != 'cutting_estimator':
        assert 'contact_mode=tracked*' in out, out
        assert 'contact is tracked from the given entry_position' in out, out
    if executable != 'friction_estimator':
        assert f'entry_position={SURFACE:g}*' in out and 'mass=0.044058*' in out, out
    assert 'built-in ones of a Gellan' not in out, out


def test_live_tare_never_completed_is_said_at_contact(ros: RosContext) -> None:
    # the surface at -1 m: the needle at 0 is inside from the first sample
    with RosProcess(EST, 'needle_pipeline', ros_args=[
            '-p', 'cutting.entry_position:=-1.0', '-p', 'friction.sigma0:=1048.0']) as proc:
        node = ros.node('tare_probe')
        joints = node.create_publisher(JointState, '/needle/joint_states', 100)
        wrenches = node.create_publisher(WrenchStamped, '/needle/wrench', 100)
        assert ros.spin_until(lambda: joints.get_subscription_count() > 0
                              and wrenches.get_subscription_count() > 0, 60.0), proc.output()
        said = 'the F/T tare never completed before contact'
        end = time.monotonic() + 60.0
        while said not in proc.output() and time.monotonic() < end:
            stamp = node.get_clock().now().to_msg()
            joint = JointState(name=['needle_insertion'], position=[0.0])
            joint.header.stamp = stamp
            wrench = WrenchStamped()
            wrench.header.stamp = stamp
            wrench.wrench.force.z = OFFSET
            joints.publish(joint)
            wrenches.publish(wrench)
            ros.spin_for(0.005)
        assert said in proc.output(), proc.output()
        assert proc.output().count(said) == 1, proc.output()


def test_pipeline_sets_a_fact_changed_at_run_time_in_every_stage(ros: RosContext,
                                                                  tmp_path: Path) -> None:
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from test_new_user import get_parameters, set_parameter

    params = facts_once(tmp_path / 'robot.yaml')
    with RosProcess(EST, 'needle_pipeline', ros_args=['--params-file', str(params)]) as proc:
        result = set_parameter(ros, '/needle/needle_pipeline', 'friction.entry_position',
                               ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                              double_value=0.03))
        assert result.successful, (result.reason, proc.output())
        values = get_parameters(ros, '/needle/needle_pipeline',
                                ['friction.entry_position', 'cutting.entry_position'])
    assert values == {'friction.entry_position': 0.03, 'cutting.entry_position': 0.03}, values
