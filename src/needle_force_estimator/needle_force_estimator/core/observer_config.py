"""The velocity observers' configuration and outputs (no rclpy).

:class:`ObserverConfig` is ``velocity_observer``'s parameter schema (each field's unit, range and
description: :func:`needle_common.params.param`); :class:`ObserverOutput` one sample's estimate,
:class:`ObserverRun` a whole run's. The observers are in :mod:`.observer`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from needle_common.arrays import BoolArray, FloatArray
from needle_common.params import ParameterConfig, param

__all__ = ['OFFLINE_VELOCITIES', 'ObserverConfig', 'ObserverOutput', 'ObserverRun']

#: Velocity of the offline tools: the live observers' (causal) or forward-backward (zero lag).
OFFLINE_VELOCITIES = ('zero_lag', 'causal')


@dataclass(frozen=True)
class ObserverConfig(ParameterConfig):
    """Parameters of the velocity observer node (``velocity_observer``).

    Each field's unit, range and description are its :func:`~.params.param` schema entry
    (``ObserverConfig.schema()``; tabulated in ``docs/parameters.md``).
    """

    joint: str = param('needle_insertion', '',
                       'Name of the joint in sensor_msgs/JointState to observe.')
    joint_scale: float = param(1.0, 'joint unit/m',
                               'k: position = joint_position / k, v = omega / k.',
                               kind='nonzero')
    fast_gains: tuple[float, float] = param((40.0, 400.0), '1/s, 1/s^2',
                                            '[a1, a2] of the fast observer (001).',
                                            kind='hurwitz')
    slow_gains: tuple[float, float] = param((9.0, 20.25), '1/s, 1/s^2',
                                            '[a1, a2] of the slow observer (001).',
                                            kind='hurwitz')
    epsilon: float = param(1.0, '-', 'High-gain parameter eps of 001 eq. 1.',
                           low=0.0, low_open=True, advanced=True)
    reset_gap: float = param(0.05, 's', 'Largest stamp gap bridged; a longer gap '
                             're-initialises the observers.', low=0.0, low_open=True,
                             advanced=True)
    acceleration_cutoff: float = param(20.0, 'Hz', 'Bandwidth of the acceleration estimate.',
                                       low=0.0, low_open=True)
    offline_velocity: str = param('zero_lag', '', "Offline tools only (process_bag): "
                                  "'zero_lag' replaces the fast velocity and the acceleration "
                                  "by forward-backward (non-causal, zero-phase) estimates "
                                  "and, in the 'detected' contact mode, starts the shaft "
                                  "contact at the puncture itself instead of at its detection; "
                                  "'causal' keeps the live observers' (the papers') and the "
                                  "live entry. Live nodes ignore it.",
                                  choices=OFFLINE_VELOCITIES)
    zero_lag_cutoff: float = param(80.0, 'Hz', 'Cutoff of the zero-lag velocity and '
                                   'acceleration filters (offline).', low=0.0, low_open=True,
                                   advanced=True)

    def __post_init__(self) -> None:
        """Validate and normalise every field (raises ConfigError)."""
        self.validate_schema()

    @property
    def acceleration_time_constant(self) -> float:
        """Time constant tau [s] of the acceleration filter, ``1 / (2 pi f_c)``."""
        return 1.0 / (2.0 * math.pi * self.acceleration_cutoff)


class ObserverOutput(NamedTuple):
    """One observer sample (SI, insertion axis).

    Attributes:
        position: Measured insertion position [m] (joint position / k).
        velocity_fast: Fast-observer velocity v_f [m/s] (needle velocity).
        velocity_slow: Slow-observer velocity v_s [m/s] (needle-tissue relative velocity).
        acceleration: Acceleration estimate [m/s^2].
        reset: True when this sample (re-)initialised the observers.

    """

    position: float
    velocity_fast: float
    velocity_slow: float
    acceleration: float
    reset: bool


class ObserverRun(NamedTuple):
    """Batch observer output, one entry per input sample.

    Rejected samples (non-finite or repeated stamp) have ``valid=False`` and NaN estimates.
    """

    position: FloatArray
    velocity_fast: FloatArray
    velocity_slow: FloatArray
    acceleration: FloatArray
    reset: BoolArray
    valid: BoolArray
