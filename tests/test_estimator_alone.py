"""A workspace without the simulator: the estimator runs on needle_msgs and needle_common alone.

needle_common and needle_force_estimator built with colcon into a temporary install space over
an underlay that holds needle_msgs alone (the suite's own install of it: its message
generation is the slow part of a build, and it is not what is tested); nothing of
needle_robot_sim on any path. It runs ``process_bag`` on a reference bag and
``needle_pipeline``, which starts, answers ``--help`` and stops cleanly on SIGINT.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from ros_harness import ROOT

VENV = Path(sys.prefix)


@pytest.fixture(scope='module')
def estimator_only(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """The environment of a shell that sourced only the estimator-only install space."""
    work = tmp_path_factory.mktemp('alone')
    src = work / 'src'
    src.mkdir()
    for package in ('needle_common', 'needle_force_estimator'):
        shutil.copytree(ROOT / 'src' / package, src / package,
                        ignore=shutil.ignore_patterns('__pycache__', '*.nbi', '*.nbc'))
    installed = str(ROOT / 'install')
    # the underlay: a folder of its own (in the suite's install colcon would chain it all)
    messages = work / 'underlay' / 'needle_msgs'
    messages.parent.mkdir()
    messages.symlink_to(ROOT / 'install' / 'needle_msgs', target_is_directory=True)
    env = {key: os.pathsep.join(entry for entry in value.split(os.pathsep)
                                if installed not in entry and 'needle_robot_sim' not in entry)
           for key, value in os.environ.items()}
    env['LD_LIBRARY_PATH'] = os.pathsep.join(
        [str(messages / 'lib'), *filter(None, [env.get('LD_LIBRARY_PATH')])])
    env['AMENT_PREFIX_PATH'] = os.pathsep.join((str(messages), str(VENV)))
    env['CMAKE_PREFIX_PATH'] = str(messages)
    env.pop('COLCON_PREFIX_PATH', None)
    env['PYTHONPATH'] = str(messages / 'lib' / f'python{sys.version_info.major}.'
                            f'{sys.version_info.minor}' / 'site-packages')
    build = subprocess.run(
        ['colcon', 'build', '--base-paths', 'src', '--event-handlers', 'console_cohesion-',
         '--cmake-args', '-DBUILD_TESTING=OFF'],
        cwd=work, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    source = f'source {work}/install/setup.bash && env -0'
    dump = subprocess.run(['bash', '-c', source], env=env, capture_output=True, timeout=60,
                          check=True).stdout.decode()
    shell = dict(item.split('=', 1) for item in dump.split('\0') if '=' in item)
    assert 'needle_robot_sim' not in shell.get('AMENT_PREFIX_PATH', '')
    assert installed not in shell.get('PYTHONPATH', '')  # the estimator is this build's
    assert not (work / 'install' / 'needle_robot_sim').exists()
    shell['CI'] = '1'
    return shell


def _ros2(env: dict[str, str], *args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([shutil.which('ros2', path=env['PATH']) or 'ros2', 'run', *args],
                          env=env, capture_output=True, text=True, check=False, **kwargs)


def test_process_bag_runs_without_the_simulator(estimator_only: dict[str, str],
                                               tmp_path: Path) -> None:
    check = subprocess.run([sys.executable, '-c', 'import needle_robot_sim'],
                           env=estimator_only, capture_output=True, text=True, check=False)
    assert check.returncode != 0, 'needle_robot_sim importable in the estimator-only shell'
    result = _ros2(estimator_only, 'needle_force_estimator', 'process_bag',
                   str(ROOT / 'bags' / 'identification_case1'), str(tmp_path / 'out'),
                   '--quiet', '--causal', timeout=300)  # (the zero-lag search: elsewhere)
    assert result.returncode == 0, result.stdout + result.stderr
    assert (tmp_path / 'out' / 'metadata.yaml').is_file()


def test_needle_pipeline_runs_without_the_simulator(estimator_only: dict[str, str]) -> None:
    help_run = _ros2(estimator_only, 'needle_force_estimator', 'needle_pipeline', '--help',
                     timeout=120)
    assert help_run.returncode == 0 and 'friction.model' in help_run.stdout, help_run.stderr
    proc = subprocess.Popen([shutil.which('ros2', path=estimator_only['PATH']) or 'ros2', 'run',
                             'needle_force_estimator', 'needle_pipeline'],
                            env=estimator_only, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    lines = []
    try:
        for line in proc.stdout:  # type: ignore[union-attr]
            lines.append(line)
            if 'needle_pipeline: friction.model=' in line:  # its start line: running
                break
        os.killpg(proc.pid, signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    output = ''.join(lines) + rest
    assert proc.returncode == 0, output
    assert 'Traceback' not in output, output
