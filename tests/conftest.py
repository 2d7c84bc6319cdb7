"""Shared fixtures for the cross-package integration tests (see ros_harness.py)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import ros_harness  # noqa: E402
from ros_harness import RosContext, isolate_environment  # noqa: E402

DOMAIN_ID = isolate_environment()


@pytest.fixture
def ros() -> Iterator[RosContext]:
    """An isolated rclpy context + executor for one test, shut down afterwards."""
    with RosContext() as context:
        yield context


@pytest.fixture(autouse=True, scope='session')
def process_logs(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The `ros_harness.RosProcess` logs of this run: in pytest's temporary tree, not /tmp."""
    ros_harness.LOG_DIR = tmp_path_factory.mktemp('process_logs')
    yield ros_harness.LOG_DIR
    ros_harness.LOG_DIR = None


def pytest_report_header(config: pytest.Config) -> str:
    return f'ROS_DOMAIN_ID={DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST'
