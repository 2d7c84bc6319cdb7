"""Foundation: the ``ros2`` entry point (run, pkg executables, pkg list) and its error paths."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ros_harness import ROOT

SHIM = ROOT / 'tools' / 'ros2'
CONTRACT_EXECUTABLES = {
    'needle_robot_sim': {'robot_sim'},
    'needle_force_estimator': {'velocity_observer', 'friction_estimator', 'cutting_estimator',
                               'needle_pipeline', 'bag_recorder', 'bag_player', 'process_bag'},
}


@pytest.fixture
def fake_prefix(tmp_path: Path) -> Path:
    """An ament prefix holding package `demo_pkg` with executables and a non-executable file."""
    (tmp_path / 'share/ament_index/resource_index/packages').mkdir(parents=True)
    (tmp_path / 'share/ament_index/resource_index/packages/demo_pkg').touch()
    (tmp_path / 'share/ament_index/resource_index/packages/empty_pkg').touch()
    lib = tmp_path / 'lib/demo_pkg'
    lib.mkdir(parents=True)
    echo = lib / 'echo_args'
    echo.write_text('#!/bin/sh\necho "argv:$*"\necho "env:$NEEDLE_PREFIX_MARK"\nexit 3\n')
    echo.chmod(0o755)
    (lib / 'data.txt').write_text('not executable')
    return tmp_path


def shim(*args: str, prefix: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    return subprocess.run([sys.executable, '-S', str(SHIM), *args], env=env,
                          capture_output=True, text=True, timeout=30)


def test_run_passes_args_and_exit_code(fake_prefix: Path) -> None:
    res = shim('run', 'demo_pkg', 'echo_args', 'a', '--ros-args', '-p', 'x:=1', prefix=fake_prefix)
    assert res.returncode == 3
    assert 'argv:a --ros-args -p x:=1' in res.stdout


def test_run_prefix(fake_prefix: Path) -> None:
    res = shim('run', '--prefix', 'env NEEDLE_PREFIX_MARK=yes', 'demo_pkg', 'echo_args',
               prefix=fake_prefix)
    assert 'env:yes' in res.stdout


def test_run_unknown_package(fake_prefix: Path) -> None:
    res = shim('run', 'no_such_pkg', 'x', prefix=fake_prefix)
    assert res.returncode == 1
    assert res.stderr.strip() == "Package 'no_such_pkg' not found"


def test_run_unknown_executable(fake_prefix: Path) -> None:
    res = shim('run', 'demo_pkg', 'data.txt', prefix=fake_prefix)
    assert res.returncode == 1
    assert res.stderr.strip() == 'No executable found'


def test_pkg_executables_and_list(fake_prefix: Path) -> None:
    res = shim('pkg', 'executables', prefix=fake_prefix)
    assert res.returncode == 0 and res.stdout.splitlines() == ['demo_pkg echo_args']
    res = shim('pkg', 'executables', '--full-path', 'demo_pkg', prefix=fake_prefix)
    assert res.stdout.strip() == str(fake_prefix / 'lib/demo_pkg/echo_args')
    res = shim('pkg', 'executables', 'no_such_pkg', prefix=fake_prefix)
    assert res.returncode == 1 and res.stderr.strip() == "Package 'no_such_pkg' not found"
    res = shim('pkg', 'list', prefix=fake_prefix)
    assert res.stdout.splitlines() == ['demo_pkg', 'empty_pkg']


def test_installed_suite_executables() -> None:
    """The ros2 on PATH (shim or real) lists the contract's executables of the built suite."""
    for package, expected in CONTRACT_EXECUTABLES.items():
        res = subprocess.run(['ros2', 'pkg', 'executables', package], capture_output=True,
                             text=True, timeout=60)
        assert res.returncode == 0, res.stderr
        listed = {line.split()[1] for line in res.stdout.splitlines()}
        assert expected <= listed, f'{package}: missing {sorted(expected - listed)}'
