"""A test run leaves no process log in the system's temporary directory.

`ros_harness.RosProcess` sends each child's output to a file. Under pytest the file is in the
session's directory of pytest's own temporary tree (`conftest.process_logs`), which pytest
prunes; a script using the harness (tools/demo.py gives its own ``log_dir``) gets a file in the
system's temporary directory that `RosProcess.stop` removes once it has read it back.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import pytest

import ros_harness
from ros_harness import RosProcess

PKG = 'needle_force_estimator'


@pytest.mark.parametrize('executable', ['bag_player', 'bag_recorder'])
def test_a_test_runs_processes_with_their_logs_in_pytest_tmp(
        executable: str, process_logs: Path) -> None:
    with RosProcess(PKG, executable, ['--help']) as proc:
        assert proc.wait(60) == 0, proc.output()
    assert proc.log_path.parent == process_logs
    assert Path(tempfile.gettempdir()) not in (proc.log_path.parent, process_logs)
    assert proc.log_path.name.startswith(f'{executable}-')
    assert 'usage' in proc.output()


def test_without_a_log_directory_stop_removes_the_log(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ros_harness, 'LOG_DIR', None)
    proc = RosProcess(PKG, 'bag_player', ['--help'])
    assert proc.log_path.parent == Path(tempfile.gettempdir())
    assert proc.wait(60) == 0, proc.output()
    assert proc.log_path.exists()
    assert proc.stop() == 0
    assert not proc.log_path.exists()
    assert 'usage' in proc.output()  # read back before the file went
