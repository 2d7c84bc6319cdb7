"""Input accounting by stamps: loss before delivery, repeats, backwards stamps, pauses."""

from __future__ import annotations

import numpy as np
import pytest

from needle_common.input_monitor import (
    DiagnosticsConfig,
    InputCounts,
    InputMonitor,
    Level,
    StampVerdict,
    input_level,
)
from needle_common.params import ConfigError


def _feed(monitor: InputMonitor, stamps) -> list[StampVerdict]:
    return [monitor.observe(float(t), arrival=float(t)) for t in stamps]


def test_complete_stream_counts_no_loss() -> None:
    monitor = InputMonitor('joint_states')
    verdicts = _feed(monitor, np.arange(1000) * 1e-3)
    assert verdicts[0] is StampVerdict.FIRST
    assert set(verdicts[1:]) == {StampVerdict.OK}
    assert monitor.counts() == InputCounts(1000, 0, 0, 0, 0)
    assert monitor.period == pytest.approx(1e-3)
    assert 'none lost' in monitor.summary()


def test_gaps_count_the_missing_samples() -> None:
    stamps = np.arange(2000) * 1e-3
    keep = np.ones(stamps.size, bool)
    keep[[100, 500, 501, 502, 1500]] = False  # 5 samples lost, in 3 gaps
    keep[1200:1210] = False  # and a gap of 10
    monitor = InputMonitor('joint_states')
    verdicts = _feed(monitor, stamps[keep])
    assert verdicts.count(StampVerdict.GAP) == 4
    assert monitor.lost == 15
    assert monitor.received == keep.sum()
    assert monitor.counts().loss_fraction() == pytest.approx(15 / 2000)
    assert '15 lost before delivery (0.75 %)' in monitor.summary()


def test_jittered_stamps_are_not_loss() -> None:
    rng = np.random.default_rng(3)
    stamps = np.arange(5000) * 5e-3 + rng.uniform(-1e-3, 1e-3, 5000)  # 200 Hz +- 1 ms
    monitor = InputMonitor('wrench')
    _feed(monitor, stamps)
    assert monitor.lost == 0
    assert monitor.period == pytest.approx(5e-3, rel=0.1)


def test_repeat_backwards_and_pause_rules() -> None:
    monitor = InputMonitor('wrench', pause_limit=1.0)
    stamps = list(np.arange(100) * 5e-3)
    _feed(monitor, stamps)
    assert monitor.observe(stamps[-1]) is StampVerdict.REPEATED  # same stamp again
    assert monitor.observe(stamps[-1] - 0.1) is StampVerdict.BACKWARDS
    # the stamp went back: the next sample is accounted against the new (earlier) stamp
    assert monitor.observe(stamps[-1] - 0.1 + 5e-3) is StampVerdict.OK
    assert monitor.observe(100.0) is StampVerdict.PAUSE  # seconds ahead: a pause, not loss
    assert monitor.observe(100.005) is StampVerdict.OK
    assert monitor.counts() == InputCounts(105, 0, 1, 1, 1)
    assert '1 repeated, 1 went back, 1 pauses' in monitor.summary()


def test_no_loss_counted_before_the_period_is_known() -> None:
    monitor = InputMonitor('joint_states', min_intervals=8)
    _feed(monitor, [0.0, 0.001, 0.005, 0.006])  # a gap among the first intervals
    assert monitor.lost == 0 and monitor.period is None


def test_age() -> None:
    monitor = InputMonitor('x')
    assert monitor.age(5.0) is None
    monitor.observe(0.0, arrival=2.0)
    assert monitor.age(5.0) == pytest.approx(3.0)


def test_levels_follow_the_thresholds() -> None:
    config = DiagnosticsConfig(loss_warn=0.01, loss_error=0.1, timeout_warn=1.0,
                               timeout_error=5.0)
    fine = InputCounts(1000, 0, 0, 0, 0)
    assert input_level(config, fine, 0.01) == (Level.OK, 'receiving')
    assert input_level(config, fine, None)[0] is Level.WARN
    assert input_level(config, fine, 2.0) == (Level.WARN, 'no input for 2.0 s')
    assert input_level(config, fine, 6.0) == (Level.ERROR, 'no input for 6.0 s')
    assert input_level(config, InputCounts(980, 20, 0, 0, 0), 0.0)[0] is Level.WARN
    assert input_level(config, InputCounts(800, 200, 0, 0, 0), 0.0)[0] is Level.ERROR
    assert input_level(config, InputCounts(1000, 0, 1, 0, 0), 0.0)[0] is Level.WARN


def test_diagnostics_config_is_validated() -> None:
    assert DiagnosticsConfig.from_parameters({}).to_parameters()['period'] == 1.0
    with pytest.raises(ConfigError, match='loss_warn=2.0'):
        DiagnosticsConfig(loss_warn=2.0)
    with pytest.raises(ConfigError, match='timeout_error'):
        DiagnosticsConfig(timeout_warn=3.0, timeout_error=1.0)
    with pytest.raises(ConfigError, match='period'):
        DiagnosticsConfig(period=0.0)
