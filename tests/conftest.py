"""Shared fixtures for the cross-package integration tests (see ros_harness.py)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from ros_harness import RosContext, isolate_environment  # noqa: E402

DOMAIN_ID = isolate_environment()


@pytest.fixture
def ros() -> Iterator[RosContext]:
    """An isolated rclpy context + executor for one test, shut down afterwards."""
    with RosContext() as context:
        yield context


def pytest_report_header(config: pytest.Config) -> str:
    return f'ROS_DOMAIN_ID={DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST'
