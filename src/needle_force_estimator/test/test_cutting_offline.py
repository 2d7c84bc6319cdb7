"""The offline cutting run's vectorised interpolation equals the live buffer's, bit for bit."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

try:
    import needle_force_estimator  # noqa: F401
except ImportError:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from needle_force_estimator.core import cutting_batch  # noqa: E402
from needle_force_estimator.core.cutting_config import CuttingConfig  # noqa: E402
from needle_force_estimator.core.estimate_buffer import (  # noqa: E402
    EstimateBuffer,
    interpolated_estimates,
    pushed_estimates,
)


def _same(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x.status == y.status
        assert np.array_equal(np.array(x[:7]), np.array(y[:7]), equal_nan=True), (x, y)
        # bit for bit (signed zeros too)
        assert np.array(x[:7]).tobytes() == np.array(y[:7]).tobytes() or \
            np.isnan(np.array(x[:7])).any()


def _case(rng: np.random.Generator, m: int, n: int, rate: float, jitter: float,
          gaps: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    stamps = 10.0 + np.cumsum(rng.uniform(1 / rate * (1 - jitter), 1 / rate * (1 + jitter), m))
    if gaps and m > 20:
        stamps[m // 2:] += 0.3  # a gap longer than max_estimate_age
    values = rng.normal(size=(m, 6))
    start, stop = (stamps[0], stamps[-1]) if m else (10.0, 11.0)
    wrench = np.sort(rng.uniform(start - 0.1, stop + 0.1, n))
    if m > 5 and n > 5:
        wrench[:3] = stamps[:3]  # exact hits
        wrench[3] = stamps[4] + 5e-7  # within tolerance
        wrench = np.sort(wrench)
    return stamps, values, wrench


@pytest.mark.parametrize('seed', range(12))
@pytest.mark.parametrize('capacity', [2, 7, 1000])
def test_interpolated_equals_pushed(seed, capacity):
    rng = np.random.default_rng(seed)
    config = CuttingConfig(buffer_capacity=capacity)
    m = int(rng.integers(0, 400))
    stamps, values, wrench = _case(rng, m, int(rng.integers(0, 200)), rate=1000.0,
                                   jitter=0.9, gaps=bool(seed % 2))
    fast = interpolated_estimates(EstimateBuffer.from_config(config), config.max_wait, wrench,
                                 stamps, values if m else np.empty((0, 6)))
    assert fast is not None
    slow = pushed_estimates(EstimateBuffer.from_config(config), config.max_wait,
                            wrench.tolist(), stamps, [values[:, k] for k in range(6)])
    _same(fast.estimates(), slow)


def test_interpolated_refuses_what_it_cannot_mirror():
    config = CuttingConfig()
    buffer = EstimateBuffer.from_config(config)
    values = np.zeros((3, 6))
    wrench = np.array([1.0])
    assert interpolated_estimates(buffer, 0.02, wrench, np.array([1.0, 1.0 + 1e-7, 2.0]),
                                 values) is None  # merged rows
    values[1, 2] = np.nan
    assert interpolated_estimates(buffer, 0.02, wrench, np.array([1.0, 1.5, 2.0]),
                                 values) is None  # refused push
    assert interpolated_estimates(buffer, 0.02, np.array([np.nan]), np.array([1.0, 1.5, 2.0]),
                                 np.zeros((3, 6))) is None


@pytest.mark.parametrize('seed', range(4))
def test_run_equals_the_pushing_loop(seed, monkeypatch):
    rng = np.random.default_rng(100 + seed)
    config = CuttingConfig()
    stamps, values, wrench = _case(rng, 3000, 600, rate=1000.0, jitter=0.3, gaps=True)
    position = np.cumsum(np.full(3000, 1e-5))
    args = (config, wrench, rng.normal(size=600), stamps, position, *values[:, 1:5].T)
    if seed == 3:
        args[4][100] = np.nan  # a refused estimate: the pushing loop runs
    estimates = cutting_batch.EstimateSeries(*args[3:], values[:, 5])
    fast = cutting_batch.run(*args[:3], estimates)
    monkeypatch.setattr(cutting_batch, 'interpolated_estimates', lambda *a: None)
    slow = cutting_batch.run(*args[:3], estimates)
    for a, b in zip(fast, slow, strict=True):
        assert a.dtype == b.dtype
        assert a.tobytes() == b.tobytes()
