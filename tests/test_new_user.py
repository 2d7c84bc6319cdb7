"""A new user's first hour, one test group per point a newcomer tripped over.

Each test starts the installed executable the way the README says, makes the mistake a newcomer
makes, and asserts the one-line message and exit code, or reads the applied values back over the
parameter services.
"""

from __future__ import annotations

import csv
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rosgraph_msgs.msg import Clock

from needle_msgs.msg import CuttingForce, FrictionEstimate, InsertionTruth

from ros_harness import ROOT, RosContext, RosProcess, reliable_qos

EST = 'needle_force_estimator'
CFG = ROOT / 'install/needle_force_estimator/share/needle_force_estimator/config'
BAGS = ROOT / 'bags'
SHIM = ROOT / 'tools' / 'ros2'
ESTIMATORS = ('velocity_observer', 'friction_estimator', 'cutting_estimator', 'needle_pipeline')


def run(package: str, executable: str, *args: str, timeout: float = 90.0
        ) -> subprocess.CompletedProcess[str]:
    """Run an executable to completion through ``ros2 run``; stdout and stderr apart."""
    return subprocess.run([shutil.which('ros2') or 'ros2', 'run', package, executable, *args],
                          capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def own_lines(text: str) -> list[str]:
    """Printed lines without Fast DDS's shared-memory transport noise."""
    return [line for line in text.splitlines() if line.strip() and 'RTPS_' not in line]


def one_line_error(result: subprocess.CompletedProcess[str]) -> str:
    """Assert exit code 2 and exactly one line on stderr (no traceback); return the line."""
    lines = own_lines(result.stderr)
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    assert len(lines) == 1, lines
    assert 'Traceback' not in result.stderr + result.stdout
    return lines[0]


def call(ros: RosContext, client, request):
    """Call a service; retry when the first answer does not come (a request sent right as the
    service is discovered can be lost before its reply path is matched)."""
    assert ros.spin_until(client.service_is_ready, 60.0), client.srv_name
    for _ in range(6):
        future = client.call_async(request)
        if ros.spin_until(future.done, 10.0):
            return future.result()
    raise AssertionError(f'{client.srv_name}: no answer')


def get_parameters(ros: RosContext, node: str, names: list[str]) -> dict[str, object]:
    """Read parameters over ``node``'s get_parameters service."""
    client_node = ros.node(f'reader_{abs(hash(node)) % 10000}')
    client = client_node.create_client(GetParameters, f'{node}/get_parameters')
    reply = call(ros, client, GetParameters.Request(names=names))
    out: dict[str, object] = {}
    for name, value in zip(names, reply.values, strict=True):
        out[name] = {ParameterType.PARAMETER_DOUBLE: value.double_value,
                     ParameterType.PARAMETER_INTEGER: value.integer_value,
                     ParameterType.PARAMETER_STRING: value.string_value,
                     ParameterType.PARAMETER_BOOL: value.bool_value,
                     ParameterType.PARAMETER_DOUBLE_ARRAY: list(value.double_array_value),
                     }.get(value.type)
    return out


def set_parameter(ros: RosContext, node: str, name: str, value: ParameterValue):
    """Set one parameter over the service; return the SetParametersResult."""
    client_node = ros.node(f'setter_{abs(hash((node, name))) % 10000}')
    client = client_node.create_client(SetParameters, f'{node}/set_parameters')
    return call(ros, client, SetParameters.Request(
        parameters=[ParameterMsg(name=name, value=value)])).results[0]


def wait_for_output(proc: RosProcess, text: str, ros: RosContext, timeout: float = 60.0) -> bool:
    """Spin until ``text`` appears in the process output."""
    return ros.spin_until(lambda: text in proc.output(), timeout)


# ------------------------------------------------------------------ 1. presets that apply


def test_pipeline_takes_the_separate_nodes_files(ros: RosContext, tmp_path: Path) -> None:
    """Node-form sections map onto the prefixed names; files merge in order; -p wins."""
    second = tmp_path / 'second.yaml'
    second.write_text('/**/friction_estimator:\n  ros__parameters:\n    sigma1: 600.0\n'
                      '/**/cutting_estimator:\n  ros__parameters:\n    mass: 0.013128\n')
    with RosProcess(EST, 'needle_pipeline', ros_args=[
            '--params-file', str(CFG / 'porcine_liver.yaml'), '--params-file', str(second),
            '-p', 'friction.mu_c:=0.5']) as proc:
        values = get_parameters(ros, '/needle/needle_pipeline', [
            'friction.sigma0', 'friction.sigma1', 'friction.contact_mode', 'friction.mu_c',
            'friction.sigma2', 'cutting.mass', 'observer.slow_gains',
            'qos_overrides./needle/joint_states.subscription.depth'])
        assert wait_for_output(proc, 'needle_pipeline: friction.model=III-B*', ros), \
            proc.output()
    import yaml

    preset = yaml.safe_load((CFG / 'porcine_liver.yaml').read_text())
    fitted = preset['/**/friction_estimator']['ros__parameters']
    assert values == {
        'friction.sigma0': fitted['sigma0'], 'friction.sigma1': 600.0,
        'friction.contact_mode': 'detected', 'friction.mu_c': 0.5,
        'friction.sigma2': fitted['sigma2'], 'cutting.mass': 0.013128,
        'observer.slow_gains': [9.0, 20.25],
        'qos_overrides./needle/joint_states.subscription.depth': 1000}, proc.output()


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def test_bags_readme_replay_gives_good_estimates(ros: RosContext) -> None:
    """bags/README.md's replay (needle_pipeline + porcine_liver.yaml, bag_player) is accurate."""
    readme = (BAGS / 'README.md').read_text()
    assert ('needle_pipeline --ros-args -p use_sim_time:=true --params-file install/'
            'needle_force_estimator/share/needle_force_estimator/config/porcine_liver.yaml'
            in readme)
    assert 'bag_player bags/insert_12mm_s' in readme
    node = ros.node('replay_listener', namespace='needle')
    got: dict[str, dict] = {'cutting_force': {}, 'friction': {}, 'sim/truth': {}}
    types = {'cutting_force': CuttingForce, 'friction': FrictionEstimate,
             'sim/truth': InsertionTruth}
    for topic, cls in types.items():
        node.create_subscription(
            cls, topic, lambda m, t=topic: got[t].__setitem__(
                (m.header.stamp.sec, m.header.stamp.nanosec), m), reliable_qos(50000))
    with RosProcess(EST, 'needle_pipeline', ros_args=[
            '-p', 'use_sim_time:=true', '--params-file',
            'install/needle_force_estimator/share/needle_force_estimator/config/'
            'porcine_liver.yaml'], cwd=ROOT) as pipeline:
        assert ros.spin_until(lambda: node.count_publishers('/needle/cutting_force') >= 1, 60.0)
        # the player waits for the pipeline's inputs, not this listener's truth (under load
        # the pipeline matched them after the player had started: the tare and the entry
        # then came from the needle already pressing the tissue, entry 10.8 mm)
        player = RosProcess(EST, 'bag_player', ['bags/insert_12mm_s', '--wait-topics',
                                                 '/needle/joint_states', '/needle/wrench',
                                                 '--delay', '1.0'], cwd=ROOT)
        assert ros.spin_until(lambda: player.returncode is not None, 120.0), player.output()
        assert player.returncode == 0, player.output()
        ros.spin_until(lambda: len(got['cutting_force']) >= len(got['sim/truth']) > 0, 10.0)
        player.stop()
        assert pipeline.returncode is None, pipeline.output()
        pipeline_log = pipeline.output()
    keys = sorted(got['cutting_force'].keys() & got['sim/truth'].keys())
    assert len(keys) >= 0.9 * 5394, len(keys)  # best-effort input: a few may drop under load
    truth = [got['sim/truth'][k] for k in keys]
    est = np.array([got['cutting_force'][k].cutting_force for k in keys])
    true = np.array([t.cutting_force for t in truth])
    # estimates flagged stale (friction held past max_wait: on a busy core the pipeline may
    # fall behind the bag's real-time replay) say so themselves: counted, not scored
    stale = np.array([got['cutting_force'][k].estimate_stale for k in keys])
    assert stale.mean() < 0.1, (stale.sum(), len(keys))
    cutting = (np.array([t.phase for t in truth]) == CuttingForce.PHASE_CUTTING) & ~stale
    assert cutting.sum() > 500
    # process_bag on the same bag and preset: 84 mN (bags/README.md); live within noise
    last = got['cutting_force'][keys[-1]]
    seen = (f'entry {last.entry_position} m, {last.puncture_count} punctures (truth '
            f'{truth[-1].max_depth} m deep), '
            f'{sum(m.estimate_stale for m in got["cutting_force"].values())} stale of '
            f'{len(got["cutting_force"])}; the pipeline said:\n{pipeline_log[-3000:]}')
    assert _rmse(est[cutting], true[cutting]) < 0.15, seen
    fkeys = sorted(got['friction'].keys() & got['sim/truth'].keys())
    f_est = np.array([got['friction'][k].force for k in fkeys])
    f_true = np.array([got['sim/truth'][k].friction_force for k in fkeys])
    assert _rmse(f_est, f_true) < 0.15  # 77 mN offline; the defaults give 270 mN


@pytest.mark.parametrize('preset_file', ['porcine_liver.yaml', 'porcine_tissue.yaml',
                                         'gellan_a_needle_a.yaml'])
def test_fitted_preset_is_its_fit(tmp_path: Path, preset_file: str) -> None:
    """A fitted preset's friction and tissue values are the identify fit its comment names."""
    import re

    import yaml

    text = (CFG / preset_file).read_text()
    command = re.search(r'#   ros2 run needle_force_estimator identify (.*?)\n#( *\(|[^ ])', text,
                        re.S)
    assert command, f'{preset_file} names no identify command'
    args = command.group(1).replace('\\\n#', ' ').replace('$CFG', str(CFG)).split()
    args = [str(ROOT / arg) if arg.startswith('bags/') else arg for arg in args]
    args[args.index('--output') + 1] = str(tmp_path / 'fitted.yaml')
    args[args.index('--report') + 1] = str(tmp_path / 'report')
    result = run(EST, 'identify', *args, '--quiet')
    assert result.returncode == 0, result.stderr
    fitted = yaml.safe_load((tmp_path / 'fitted.yaml').read_text())
    got = fitted['/**/friction_estimator']['ros__parameters']
    preset = yaml.safe_load(text)['/**/friction_estimator']['ros__parameters']
    assert preset['tissue'] == got['tissue'] == 'kelvin_voigt'
    for name in ('sigma0', 'sigma1', 'sigma2', 'mu_c', 'mu_s', 'alpha', 'lambda',
                 'tissue_stiffness', 'tissue_damping'):
        assert preset[name] == pytest.approx(got[name], rel=2e-3, abs=1e-6), name


# ------------------------------------------------------------------ 2. misspelt names


@pytest.mark.parametrize(('package', 'executable', 'args', 'expected'), [
    (EST, 'friction_estimator', ['-p', 'modle:=II'],
     "modle: unknown parameter of friction_estimator; did you mean 'model'?"),
    ('needle_robot_sim', 'robot_sim', ['-p', 'profile.sped:=0.01'],
     "profile.sped: unknown parameter of robot_sim; did you mean 'profile.speed'?"),
    (EST, 'needle_pipeline', ['-p', 'cutting.mas:=0.01'], "did you mean 'cutting.mass'?"),
])
def test_misspelt_parameter_refused_at_start(package: str, executable: str, args: list[str],
                                             expected: str) -> None:
    line = one_line_error(run(package, executable, '--ros-args', *args))
    assert expected in line, line


@pytest.mark.parametrize(('executable', 'old', 'expected'), [
    ('friction_estimator', 'tissue_damping: -1.0', "write 'tissue: unknown' (the default)"),
    ('needle_pipeline', 'tissue_damping: 0.0', "write 'tissue: rigid' and drop tissue_damping"),
    ('needle_pipeline', 'tissue_stiffness: 300.0\n    tissue_damping: 60.0',
     "write 'tissue: kelvin_voigt' beside tissue_stiffness and tissue_damping"),
])
def test_an_old_tissue_file_is_told_what_to_write(executable: str, old: str, expected: str,
                                                  tmp_path: Path) -> None:
    # a user's file from before the tissue parameter: refused at start, the new line named
    path = tmp_path / 'old.yaml'
    path.write_text(f'/**/friction_estimator:\n  ros__parameters:\n    {old}\n')
    line = one_line_error(run(EST, executable, '--ros-args', '--params-file', str(path)))
    assert 'without tissue: the tissue_damping -1 / 0 / > 0 convention is replaced' in line, line
    assert expected in line, line


@pytest.mark.parametrize('executable', ['cutting_estimator', 'needle_pipeline'])
def test_misspelt_section_refused(executable: str, tmp_path: Path) -> None:
    path = tmp_path / 'typo.yaml'
    path.write_text('/**/cuting_estimator:\n  ros__parameters:\n    mass: 0.013\n')
    line = one_line_error(run(EST, executable, '--ros-args', '--params-file', str(path)))
    assert "section '/**/cuting_estimator' names no node; did you mean 'cutting_estimator'?" \
        in line, line


def test_misspelt_key_in_node_section_refused_by_pipeline(tmp_path: Path) -> None:
    path = tmp_path / 'typo.yaml'
    path.write_text('/**/friction_estimator:\n  ros__parameters:\n    sigma_0: 1000.0\n')
    line = one_line_error(run(EST, 'needle_pipeline', '--ros-args', '--params-file', str(path)))
    assert "sigma_0: unknown parameter of friction_estimator; did you mean 'sigma0'?" in line


SHARED = ('/**:\n  ros__parameters:\n    fast_gains: [40.0, 400.0]\n'
          '    slow_gains: [9.0, 20.25]\n    joint: needle_insertion\n')


@pytest.mark.parametrize('executable', ['velocity_observer', 'friction_estimator',
                                        'cutting_estimator', 'needle_pipeline'])
def test_a_shared_section_reaches_the_nodes_that_declare_its_keys(
        ros: RosContext, tmp_path: Path, executable: str) -> None:
    # one file with a /** section for all nodes, as ROS 2 users keep: each node takes the
    # names it declares (needle_pipeline: in its stages) and starts; a misspelling still stops
    path = tmp_path / 'shared.yaml'
    path.write_text(SHARED)
    with RosProcess(EST, executable, ros_args=['--params-file', str(path)]) as proc:
        # the start line comes at the end of the node's construction, after the name checks
        assert ros.spin_until(lambda: f'{executable}: ' in proc.output()
                              or proc.returncode is not None, 60.0), proc.output()
        assert proc.returncode is None, proc.output()
        if executable == 'velocity_observer':
            assert 'fast_gains=[40.0, 400.0]*' in proc.output(), proc.output()
    path.write_text(SHARED + '    sigam0: 5.0\n')
    line = one_line_error(run(EST, executable, '--ros-args', '--params-file', str(path)))
    assert "sigam0: unknown parameter" in line and "did you mean 'sigma0'?" in line, line


def test_process_bag_takes_a_shared_section(tmp_path: Path) -> None:
    from needle_force_estimator.offline.whole_bag import load_configs

    path = tmp_path / 'shared.yaml'
    path.write_text(SHARED)
    configs = load_configs(path)
    assert configs.observer.fast_gains == (40.0, 400.0)
    assert configs.observer.slow_gains == (9.0, 20.25)
    path.write_text(SHARED + '    sigam0: 5.0\n')
    line = one_line_error(run(EST, 'process_bag', str(BAGS / 'insert_25mm_s'),
                              str(tmp_path / 'out'), '--params-file', str(path), '--quiet'))
    assert "did you mean 'sigma0'?" in line, line


def test_a_stage_name_without_its_prefix_is_suggested() -> None:
    line = one_line_error(run(EST, 'needle_pipeline', '--ros-args', '-p', 'model:=II'))
    assert "did you mean 'friction.model'?" in line, line
    line = one_line_error(run(EST, 'needle_pipeline', '--ros-args', '-p', 'sigma0:=5.0'))
    assert "did you mean 'friction.sigma0'?" in line, line


def test_misspelt_parameter_refused_at_run_time(ros: RosContext) -> None:
    with RosProcess(EST, 'friction_estimator') as proc:
        result = set_parameter(ros, '/needle/friction_estimator', 'modle',
                               ParameterValue(type=ParameterType.PARAMETER_STRING,
                                              string_value='II'))
        assert not result.successful
        assert "did you mean 'model'?" in result.reason, result.reason
        assert proc.returncode is None, proc.output()


def test_process_bag_merges_files_and_refuses_unknown_keys(tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**/cutting_estimator:\n  ros__parameters:\n    mas: 0.01\n')
    out = tmp_path / 'out'
    line = one_line_error(run(EST, 'process_bag', str(BAGS / 'insert_25mm_s'), str(out),
                              '--params-file', str(CFG / 'porcine_liver.yaml'),
                              '--params-file', str(bad), '--quiet'))
    assert "mas: unknown parameter of cutting_estimator; did you mean 'mass'?" in line
    assert not out.exists()


# ------------------------------------------------------------------ 3. --help


@pytest.mark.parametrize('executable', [*ESTIMATORS, 'robot_sim'])
def test_help_lists_topics_and_every_parameter(executable: str) -> None:
    package = 'needle_robot_sim' if executable == 'robot_sim' else EST
    for args in (['--help'], ['--ros-args', '--help']):
        result = run(package, executable, *args, timeout=60.0)
        assert result.returncode == 0, result.stderr
        assert 'Traceback' not in result.stderr
        text = result.stdout
        assert 'topics' in text and 'parameters' in text
        if executable == 'robot_sim':
            assert 'profile.speed' in text and 'real_time_factor [-] = 1.0' in text
            continue
        from needle_force_estimator.ros import pipeline_node
        stages = (pipeline_node.STAGES if executable == 'needle_pipeline' else
                  [('', {'velocity_observer': pipeline_node.ObserverConfig,
                         'friction_estimator': pipeline_node.FrictionConfig,
                         'cutting_estimator': pipeline_node.CuttingConfig}[executable])])
        for prefix, cls in stages:
            for name, spec in cls.schema().items():
                full = f'{prefix}.{name}' if prefix else name
                unit = f' [{spec.unit}]' if spec.unit else ''
                assert f'  {full}{unit} = ' in text, full
                assert spec.range_text() in text


@pytest.mark.parametrize('executable', ['bag_player', 'bag_recorder', 'process_bag'])
def test_bag_tools_help(executable: str) -> None:
    result = run(EST, executable, '--help')
    assert result.returncode == 0 and 'usage:' in result.stdout


def _shim(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-S', str(SHIM), *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


def test_ros2_fallback_param_and_topic(ros: RosContext) -> None:
    with RosProcess(EST, 'friction_estimator', ros_args=[
            '--params-file', str(CFG / 'porcine_liver.yaml')]) as proc:
        assert wait_for_output(proc, 'friction_estimator: model=', ros), proc.output()
        got = _shim('param', 'get', '/needle/friction_estimator', 'sigma2')
        import yaml

        preset = yaml.safe_load((CFG / 'porcine_liver.yaml').read_text())
        sigma2 = preset['/**/friction_estimator']['ros__parameters']['sigma2']
        assert got.returncode == 0 and got.stdout.strip() == f'Double value is: {sigma2}', got
        described = _shim('param', 'describe', '/needle/friction_estimator', 'sigma0')
        assert 'Bristle stiffness sigma0. [N/m] (allowed: > 0)' in described.stdout
        listed = _shim('param', 'list', '/needle/friction_estimator')
        assert '  contact_mode' in listed.stdout.splitlines()
        topics = _shim('topic', 'list')
        assert '/needle/friction' in topics.stdout.splitlines(), topics
        wrong = _shim('param', 'get', '/needle/friction_estimator', 'modle')
        assert wrong.returncode == 1 and 'did you mean model?' in wrong.stderr
    other = _shim('bag', 'record')
    assert other.returncode == 2 and 'param' in other.stderr and 'topic' in other.stderr


def test_ros2_fallback_topic_echo_and_hz(ros: RosContext) -> None:
    node = ros.node('clock_source')
    pub = node.create_publisher(Clock, '/clock', 10)
    timer = node.create_timer(0.01, lambda: pub.publish(Clock()))
    echo = subprocess.Popen([sys.executable, '-S', str(SHIM), 'topic', 'echo', '/clock',
                             '--once'], stdout=subprocess.PIPE, text=True)
    hz = subprocess.Popen([sys.executable, '-S', str(SHIM), 'topic', 'hz', '/clock', '-n', '2'],
                          stdout=subprocess.PIPE, text=True)
    try:
        assert ros.spin_until(lambda: echo.poll() is not None and hz.poll() is not None, 60.0)
        assert 'clock:' in echo.stdout.read()
        rates = [float(line.split()[-1]) for line in hz.stdout.read().splitlines()
                 if line.startswith('average rate:')]
        assert len(rates) == 2 and all(20.0 < r < 200.0 for r in rates), rates
    finally:
        timer.cancel()
        for proc in (echo, hz):
            if proc.poll() is None:
                proc.kill()


# ------------------------------------------------------------------ 4. what nodes say


def test_estimators_say_what_they_run_and_warn_about_silent_inputs(ros: RosContext) -> None:
    with RosProcess(EST, 'cutting_estimator', ros_args=[
            '-p', 'use_sim_time:=true', '-r', 'wrench:=wrenchh']) as proc:
        assert wait_for_output(proc, 'no publisher on /needle/velocity after 3 s', ros), \
            proc.output()
        out = proc.output()
    start = next(line for line in out.splitlines() if 'cutting_estimator: mass=' in line)
    assert 'in /needle/wrenchh (depth 1000)' in start and 'sim time' in start, start
    assert 'no publisher on /needle/wrenchh' in out


def test_robot_sim_says_it_compiles_and_summarises_an_early_stop(ros: RosContext) -> None:
    with RosProcess('needle_robot_sim', 'robot_sim', ros_args=[
            '-p', 'preset:=porcine_liver', '-p', 'start_delay:=0.0']) as proc:
        assert wait_for_output(proc, 'preparing the physics kernel', ros), proc.output()
        assert wait_for_output(proc, 'physics kernel ready', ros, 120.0), proc.output()
        code = proc.stop()
    out = proc.output()
    assert code == 0, out
    assert 'stopped early at ' in out and 'joint samples published' in out, out


# ------------------------------------------------------------------ 5. one-line errors, Ctrl-C


@pytest.mark.parametrize(('args', 'expected'), [
    (['--params-file', '/no/such/params.yaml'],
     'parameter file /no/such/params.yaml: no such file'),
    (['-p', 'sigma0:=-1.0'], 'invalid parameter sigma0=-1.0: must be > 0.0'),
    (['-p', 'model:=IV'], "invalid parameter model='IV': must be one of"),
])
def test_ordinary_mistakes_are_one_line(args: list[str], expected: str) -> None:
    line = one_line_error(run(EST, 'friction_estimator', '--ros-args', *args))
    assert expected in line, line


@pytest.mark.parametrize('executable', ESTIMATORS)
def test_ctrl_c_is_clean(executable: str, ros: RosContext) -> None:
    proc = RosProcess(EST, executable)
    try:
        assert wait_for_output(proc, f'{executable}: ', ros), proc.output()
    finally:
        code = proc.stop()
    out = proc.output()
    assert code == 0, out
    assert 'Failed to publish log message' not in out, out
    assert 'Traceback' not in out and 'RuntimeError' not in out, out
    assert 'samples' in out.splitlines()[-1] or 'published' in out.splitlines()[-1], out


# ------------------------------------------------------------------ 6. tool options


def test_player_no_clock_is_honoured(ros: RosContext) -> None:
    """The reference bags carry /clock: --no-clock plays none of it, without it the bag's."""
    from geometry_msgs.msg import WrenchStamped
    node = ros.node('clock_listener', namespace='needle')
    for no_clock in (True, False):
        clocks: list = []
        wrenches: list = []
        subs = [node.create_subscription(Clock, '/clock', clocks.append, reliable_qos()),
                node.create_subscription(WrenchStamped, '/needle/wrench', wrenches.append,
                                         reliable_qos())]
        args = [str(BAGS / 'insert_25mm_s'), '--duration', '3.0', '--wait-for-subscribers', '1',
                '--delay', '1.0']
        with RosProcess(EST, 'bag_player', args + (['--no-clock'] if no_clock else [])) as p:
            assert ros.spin_until(lambda p=p: p.returncode is not None, 60.0), p.output()
            assert p.returncode == 0, p.output()
        ros.spin_for(0.5)
        assert len(wrenches) > 100, (no_clock, len(wrenches))
        assert (clocks == []) if no_clock else (len(clocks) > 100), (no_clock, len(clocks))
        for sub in subs:
            node.destroy_subscription(sub)


def test_player_topics_matching_nothing() -> None:
    line = one_line_error(run(EST, 'bag_player', str(BAGS / 'insert_25mm_s'),
                              '--topics', '/needle/wrenchh'))
    assert 'did you mean /needle/wrench?' in line and 'none is in' in line, line


def test_recorder_warns_about_an_absent_topic(ros: RosContext, tmp_path: Path) -> None:
    node = ros.node('wrench_source', namespace='needle')
    from geometry_msgs.msg import WrenchStamped
    pub = node.create_publisher(WrenchStamped, 'wrench', 10)
    timer = node.create_timer(0.05, lambda: pub.publish(WrenchStamped()))
    try:
        with RosProcess(EST, 'bag_recorder', ['-o', str(tmp_path / 'bag'), '/needle/wrenchh',
                                              '--absent-warning', '6']) as rec:
            assert wait_for_output(rec, 'no publisher after 6 s', ros), rec.output()
        assert 'nearest existing topic: /needle/wrench' in rec.output(), rec.output()
    finally:
        timer.cancel()


def test_process_bag_csv_checks_and_columns(tmp_path: Path) -> None:
    out = tmp_path / 'out'
    line = one_line_error(run(EST, 'process_bag', str(BAGS / 'insert_25mm_s'), str(out),
                              '--csv', str(tmp_path / 'missing' / 'x.csv'), '--quiet'))
    assert 'folder' in line and 'does not exist' in line
    assert not out.exists()  # refused before the bag was written
    table = tmp_path / 'x.csv'
    table.write_text('keep me')
    line = one_line_error(run(EST, 'process_bag', str(BAGS / 'insert_25mm_s'), str(out),
                              '--csv', str(table), '--quiet'))
    assert 'file exists' in line and table.read_text() == 'keep me' and not out.exists()
    result = run(EST, 'process_bag', str(BAGS / 'insert_25mm_s'), str(out), '--csv', str(table),
                 '--overwrite', '--params-file', str(CFG / 'porcine_liver.yaml'), '--quiet')
    assert result.returncode == 0, result.stderr
    with table.open() as handle:
        rows = list(csv.DictReader(handle))
    header = list(rows[0])
    for column in ('stamp [s]', 'force_z [N]', 'cutting_force [N]', 'velocity_fast [m/s]',
                   'entry_position [m]', 'phase', 'truth_cutting_force [N]', 'truth_phase'):
        assert column in header, header
    phases = {row['phase'] for row in rows}
    assert {'outside', 'cutting', 'retracting'} <= phases, phases
    speed = max(abs(float(row['velocity_fast [m/s]'])) for row in rows)
    assert speed == pytest.approx(0.0254, rel=0.1)


def test_truncated_bag_message_names_the_command(tmp_path: Path) -> None:
    bag = tmp_path / 'killed'
    bag.mkdir()
    data = next((BAGS / 'insert_25mm_s').glob('*.mcap')).read_bytes()
    (bag / 'killed_0.mcap').write_bytes(data[:len(data) // 2])  # killed mid-chunk
    line = one_line_error(run(EST, 'process_bag', str(bag), str(tmp_path / 'o'), '--quiet'))
    assert 'bag_recorder --repair' in line, line


# ------------------------------------------------------------------ 7. docs in the repository


def test_docs_are_in_the_repository_and_generated_tables_current() -> None:
    readme = (ROOT / 'README.md').read_text()
    assert '../shared' not in readme
    for page in ('contract.md', 'models.md', 'presets.md', 'parameters.md'):
        assert (ROOT / 'docs' / page).is_file(), page
    check = subprocess.run([sys.executable, str(ROOT / 'tools' / 'gen_param_docs.py'),
                            '--check'], capture_output=True, text=True, timeout=120)
    assert check.returncode == 0, check.stdout + check.stderr



@pytest.mark.parametrize(('package', 'executable', 'args', 'expected'), [
    ('needle_robot_sim', 'robot_sim', ['-p', 'profile.speed:=5.0'],
     'robot_sim: invalid parameter profile.speed=5.0: must be in [1e-06, 1]'),
    (EST, 'friction_estimator', ['-p', 'sigma0:=-1.0'],
     'friction_estimator: invalid parameter sigma0=-1.0: must be > 0'),
])
def test_one_error_format_for_a_value_out_of_range(package: str, executable: str,
                                                  args: list[str], expected: str) -> None:
    line = one_line_error(run(package, executable, '--ros-args', *args))
    assert line.startswith(expected), line


def test_every_tool_option_has_a_description_and_its_default() -> None:
    import argparse

    from needle_force_estimator.cli import identify, player, process_bag, recorder, rerun_view

    for parser in (identify._parser(), player._parser(), process_bag._parser(),
                   recorder._parser(), rerun_view.build_parser()):
        text = parser.format_help()
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, (parser.prog, action.option_strings or action.dest)
            if action.default not in (None, False, [], (), argparse.SUPPRESS) and \
                    action.option_strings:
                assert f'{action.default}' in text, (parser.prog, action.option_strings)


def test_robot_sim_help_describes_every_parameter() -> None:
    from needle_robot_sim.sim_node import help_text, physics_parameters

    text = help_text()
    assert ':data:' not in text and '``' not in text
    assert 'inputs\' QoS' not in text  # its command inputs (cmd) take no QoS overrides
    for name, spec in physics_parameters():
        assert spec.description and spec.description != name, name
        if spec.default == '':
            assert spec.range_text() != 'non-empty', name
    for name in ('robot.kp', 'encoder.resolution', 'tissue.mu1', 'profile.yaw'):
        line = next(line for line in text.splitlines() if line.startswith(f'  {name}'))
        following = text.splitlines()[text.splitlines().index(line) + 1].strip()
        assert following and following != name, (name, following)
    assert '  tissue.eta [N s/m] = ' in text and '  profile.yaw [rad] = ' in text
