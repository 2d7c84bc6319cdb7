"""The simulator's configuration: parameter specs, :class:`SimConfig` and the presets.

Every physics parameter has one flat dotted name (``tissue.sigma0``, ``ft.bias_std``, ...), the
name the ROS node declares and the presets (``config/<name>.yaml``) use. :data:`SPECS` holds
its kind and allowed range; :meth:`SimConfig.from_parameters` validates a parameter set against
it and builds the frozen sub-configurations of :mod:`robot`, :mod:`tissue` and :mod:`profiles`
(SI units; the descriptions are in those classes' docstrings).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from needle_robot_sim import tissue as ts
from needle_robot_sim.commands import CommandConfig
from needle_robot_sim.kinematics import JOINT_NAMES
from needle_robot_sim.profiles import PROFILE_NAMES, SPIN_KINDS, SPIN_PROFILES, ProfileConfig
from needle_robot_sim.robot import (
    EncoderConfig,
    ForceSensorConfig,
    NeedleConfig,
    ServoConfig,
)
from needle_robot_sim.tissue import LOAD_PROFILES, TissueConfig

__all__ = [
    'PRESET_NAMES',
    'SPECS',
    'SimConfig',
    'SimConfigError',
    'Spec',
    'load_preset',
    'parameter_names',
    'replace_config',
]

CONFIG_DIR = Path(__file__).resolve().parent.parent / 'config'

#: Preset names (files ``config/<name>.yaml``).
PRESET_NAMES: tuple[str, ...] = (
    'gellan_a_needle_a',
    'gellan_a_needle_b',
    'gellan_b_needle_a',
    'gellan_b_needle_b',
    'gelatin_5pct',
    'beef_liver',
    'porcine_liver',
    'porcine_tissue',
)


class SimConfigError(ValueError):
    """Invalid simulator configuration: names the parameter, the value and the allowed range."""



# ----------------------------------------------------------------------------- parameters
class Spec(NamedTuple):
    """Where a parameter is stored in :class:`SimConfig`, its kind and its allowed range.

    Attributes:
        section: the sub-configuration (``''``: SimConfig itself, ``'servo'``, ``'tissue'``...).
        attr: the attribute in that section.
        kind: ``float``, ``nanfloat`` (a float or NaN), ``int``, ``bool``, ``str``, ``vec5``
            (one value per joint), ``vec3`` or ``layer`` (one value per tissue layer, or one for
            all).
        lo, hi: allowed range of each value (numbers).
        choices: allowed values of a ``str`` parameter (empty: any string).

    """

    section: str
    attr: str
    kind: str
    lo: float
    hi: float
    choices: tuple[str, ...] = ()


#: Section of each name prefix; the attribute is the rest of the name, except in _PLACES.
_SECTIONS = {'': '', 'needle': 'needle', 'robot': 'servo', 'encoder': 'encoder', 'ft': 'sensor',
             'tissue': 'tissue', 'profile': 'profile', 'command': 'command'}
_PLACES = {'robot.rcm_position': ('', 'rcm_position'), 'profile': ('profile', 'name')}
#: Per-layer tissue parameters (kind ``layer``: one value per layer of
#: ``tissue.layer_depths``, or one for all): attribute -> (lo, hi).
_LAYER_RANGES = {
    'layer_depths': (0.0, 1.0), 'sigma0': (1e-3, 1e9), 'sigma1': (0.0, 1e7), 'sigma2': (-1e4, 1e5),
    'mu_s': (1e-6, 1e3), 'mu_c': (1e-6, 1e3), 'alpha': (0.0, 1e5), 'load_scale': (0.0, 1e3),
    'puncture_force': (0.0, 1e3), 'mu1': (1e-6, 1e7), 'mu2': (1e-6, 1e7), 'eta': (1e-6, 1e7),
    'cutting_et': (0.0, 1e12), 'cutting_er': (1e-6, 1e9), 'cutting_b1': (0.0, 1e6),
    'cutting_b2': (-1.0, 1.0), 'cutting_b3': (1e-9, 1e15),
}
#: name -> (kind, lo, hi[, choices]), in the order of the parameter listings.
_TABLE: dict[str, tuple[Any, ...]] = {
    'seed': ('int', 0, 2**63 - 1),
    'elements': ('int', 200, 100000),
    'dt': ('float', 1e-5, 1e-2),
    'wrench_decimation': ('int', 1, 10000),
    'exit_at_end': ('bool', 0, 1),
    'needle.mass': ('float', 1e-4, 10.0),
    'needle.outer_diameter': ('float', 1e-5, 0.01),
    'needle.length': ('float', 0.01, 1.0),
    'needle.bevel_angle': ('float', 1e-3, math.pi / 2),
    'needle.tip_type': ('str', 0, 0, ('bevel', 'conical')),
    'robot.inertia': ('vec5', 1e-9, 1e4),
    'robot.damping': ('vec5', 0.0, 1e6),
    'robot.kp': ('vec5', 0.0, 1e9),
    'robot.ki': ('vec5', 0.0, 1e11),
    'robot.kd': ('vec5', 0.0, 1e7),
    'robot.effort_limit': ('vec5', 1e-6, 1e5),
    'robot.position_min': ('vec5', -1e4, 1e4),
    'robot.position_max': ('vec5', -1e4, 1e4),
    'robot.feedforward': ('float', 0.0, 2.0),
    'robot.derivative_cutoff': ('float', 1.0, 1e5),
    'robot.rcm_position': ('vec3', -10.0, 10.0),
    'encoder.resolution': ('vec5', 0.0, 1.0),
    'ft.force_resolution': ('float', 0.0, 1.0),
    'ft.torque_resolution': ('float', 0.0, 1.0),
    'ft.force_noise_std': ('float', 0.0, 10.0),
    'ft.torque_noise_std': ('float', 0.0, 1.0),
    'ft.bias_std': ('float', 0.0, 10.0),
    'ft.bias_time_constant': ('float', 0.0, 1e6),
    'ft.force_range': ('float', 1e-3, 1e4),
    'ft.torque_range': ('float', 1e-5, 1e3),
    'ft.filter_window': ('int', 1, 1000),
    'ft.lateral_fraction': ('float', 0.0, 1.0),
    'tissue.thickness': ('float', 1e-3, 1.0),
    'tissue.surface_offset': ('float', -1.0, 1.0),
    'tissue.load_profile': ('str', 0, 0, tuple(LOAD_PROFILES)),
    'tissue.ramp_width': ('float', 1e-5, 0.1),
    'tissue.reference_length': ('float', 1e-3, 1.0),
    'tissue.bodies': ('int', 1, 50),
    'tissue.mass': ('float', 0.0, 100.0),
    'tissue.stiffness': ('float', 1e-3, 1e7),
    'tissue.damping': ('float', 0.0, 1e6),
    'tissue.motion': ('bool', 0, 1),
    'tissue.stop_velocity': ('float', 0.0, 0.1),
    'tissue.tip_relaxation': ('bool', 0, 1),
    'tissue.friction_truth': ('str', 0, 0, ts.FRICTION_TRUTHS),
    'tissue.lumped_lambda': ('float', 0.5, 5.0),
    'tissue.slow_crack_compression': ('float', 0.0, 100.0),
    'tissue.slow_crack_speed': ('float', 1e-6, 1.0),
    'tissue.slow_crack_length': ('float', 1e-6, 1.0),
    'tissue.slow_crack_relaxation_time': ('float', 1e-3, 1e4),
    **{f'tissue.{attr}': ('layer', lo, hi) for attr, (lo, hi) in _LAYER_RANGES.items()},
    'profile': ('str', 0, 0, PROFILE_NAMES),
    'profile.frequency': ('float', 1e-3, 10.0),
    'profile.amplitude': ('float', 0.0, 0.2),
    'profile.cycles': ('float', 0.1, 1000.0),
    'profile.ramp_time': ('float', 0.0, 100.0),
    'profile.outside_distance': ('float', 0.0, 0.5),
    'profile.sequence': ('str', 0, 0, ('solid', 'dashed')),
    'profile.start_depth': ('nanfloat', -0.5, 0.5),
    'profile.speed': ('float', 1e-6, 1.0),
    'profile.acceleration': ('float', 1e-4, 100.0),
    'profile.depth': ('float', -0.5, 0.5),
    'profile.hold_time': ('float', 0.0, 3600.0),
    'profile.retract': ('bool', 0, 1),
    'profile.settle_time': ('float', 0.0, 3600.0),
    'profile.end_time': ('float', 0.0, 3600.0),
    'profile.step_depth': ('float', 1e-5, 0.5),
    'profile.steps': ('int', 1, 1000),
    'profile.rotation_angle': ('float', -20.0, 20.0),
    'profile.rotation_speed': ('float', 1e-3, 100.0),
    'profile.pause_time': ('float', 0.0, 3600.0),
    'profile.v0': ('float', 1e-6, 1.0),
    'profile.modulation_amplitude': ('float', 0.0, 0.1),
    'profile.modulation_frequency': ('float', 0.0, 100.0),
    'profile.travel': ('float', 1e-4, 0.5),
    'profile.spin': ('str', 0, 0, SPIN_KINDS),
    'profile.spin_rate': ('float', -100.0, 100.0),
    'profile.spin_frequency': ('float', 1e-3, 50.0),
    'profile.spin_ramp_time': ('float', 0.0, 10.0),
    'profile.file': ('str', 0, 0),
    'profile.interpolation': ('str', 0, 0, ('linear', 'pchip')),
    'profile.yaw': ('float', -math.pi, math.pi),
    'profile.pitch': ('float', -math.pi, math.pi),
    'command.velocity_limit': ('vec5', 1e-6, 100.0),
    'command.acceleration_limit': ('vec5', 1e-4, 1e4),
    'command.timeout': ('float', 1e-3, 60.0),
    'command.path_tolerance': ('float', 0.0, 1.0),
}


def _place(name: str) -> tuple[str, str]:
    if name in _PLACES:
        return _PLACES[name]
    prefix, _, attr = name.rpartition('.')
    return _SECTIONS[prefix], attr


#: Flat parameter name -> :class:`Spec`.
SPECS: dict[str, Spec] = {name: Spec(*_place(name), *row) for name, row in _TABLE.items()}

_ALIASES = {'profile.name': 'profile'}
#: Parameters the ROS node may carry that the core ignores.
_IGNORED = ('use_sim_time', 'preset', 'qos_overrides', 'start_type_description_service')


def parameter_names() -> tuple[str, ...]:
    """All flat parameter names the core understands."""
    return tuple(SPECS)


def _flatten(data: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _range_text(spec: Spec) -> str:
    if spec.choices:
        return 'one of ' + ', '.join(repr(c) for c in spec.choices)
    if spec.kind == 'bool':
        return 'true or false'
    return f'in [{spec.lo:g}, {spec.hi:g}]'


def _coerce(name: str, spec: Spec, value: Any, n_layers: int) -> Any:
    def bad(detail: str = '') -> SimConfigError:
        extra = f' ({detail})' if detail else ''
        return SimConfigError(f'{name}={value!r}: must be {_range_text(spec)}{extra}')

    def num(x: Any) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise bad('not a number')
        f = float(x)
        if not math.isfinite(f) or not spec.lo <= f <= spec.hi:
            raise bad()
        return f

    kind = spec.kind
    if kind == 'bool':
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        raise bad('not a bool')
    if kind == 'str':
        if not isinstance(value, str) or (spec.choices and value not in spec.choices):
            raise bad()
        return value
    if kind == 'int':
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise bad('not an integer')
        if not spec.lo <= value <= spec.hi:
            raise bad()
        return int(value)
    if kind == 'float':
        return num(value)
    if kind == 'nanfloat':
        if isinstance(value, float) and math.isnan(value):
            return value
        return num(value)
    if kind in ('vec5', 'vec3'):
        n = 5 if kind == 'vec5' else 3
        if not isinstance(value, (list, tuple, np.ndarray)) or len(value) != n:
            raise bad(f'needs {n} values')
        return tuple(num(x) for x in value)
    # layer: scalar (broadcast) or one value per layer
    if isinstance(value, (list, tuple, np.ndarray)):
        if len(value) != n_layers:
            raise bad(f'needs {n_layers} values, one per layer of tissue.layer_depths')
        return tuple(num(x) for x in value)
    return (num(value),) * n_layers


@dataclass(frozen=True)
class SimConfig:
    """Complete simulator configuration (validated, SI).

    Attributes:
        seed: noise seed.
        elements: friction elements along the tissue path (>= 200).
        dt: physics step [s] (1 ms: the joint-state rate).
        wrench_decimation: steps per wrench sample (5: 200 Hz at 1 kHz).
        exit_at_end: the node stops at the end of the profile.
        rcm_position: RCM position in the world frame [m].
        needle, servo, encoder, sensor, tissue, profile, command: sub-configurations.

    """

    seed: int = 0
    elements: int = 200
    dt: float = 1e-3
    wrench_decimation: int = 5
    exit_at_end: bool = True
    rcm_position: tuple[float, ...] = (0.0, 0.0, 0.0)
    needle: NeedleConfig = field(default_factory=NeedleConfig)
    servo: ServoConfig = field(default_factory=ServoConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    sensor: ForceSensorConfig = field(default_factory=ForceSensorConfig)
    tissue: TissueConfig = field(default_factory=TissueConfig)
    profile: ProfileConfig = field(default_factory=ProfileConfig)
    command: CommandConfig = field(default_factory=CommandConfig)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], *, strict: bool = True) -> SimConfig:
        """Build and validate a configuration from flat dotted or nested parameters.

        Args:
            params: parameter values; nested mappings become dotted names; a ROS parameter
                file's ``{node: {ros__parameters: {...}}}`` wrapper is accepted.
            strict: reject unknown parameter names (the node passes False for its own ones).

        Raises:
            SimConfigError: a value is out of range or of the wrong type, a name is unknown,
                or the set is inconsistent; the message names parameter, value and range.

        """
        flat = _flat_parameters(params)
        unknown = [k for k in flat if k not in SPECS and not k.startswith(_IGNORED)]
        if unknown and strict:
            raise SimConfigError(
                f"unknown parameter(s) {sorted(unknown)}; known: see parameter_names()")
        depths = flat.get('tissue.layer_depths', TissueConfig.layer_depths)
        if isinstance(depths, (int, float)):
            depths = [depths]
        n_layers = len(depths) if isinstance(depths, (list, tuple)) and depths else 1
        sections: dict[str, dict[str, Any]] = {
            s: {} for s in ('', 'needle', 'servo', 'encoder', 'sensor', 'tissue', 'profile',
                            'command')}
        for name, spec in SPECS.items():
            if name in flat:
                sections[spec.section][spec.attr] = _coerce(name, spec, flat[name], n_layers)
        tissue_defaults = TissueConfig()
        for f in fields(TissueConfig):  # broadcast single-layer defaults to the layer count
            layer_spec = SPECS.get(f'tissue.{f.name}')
            if layer_spec and layer_spec.kind == 'layer' and f.name not in sections['tissue']:
                default = getattr(tissue_defaults, f.name)
                if f.name == 'layer_depths':
                    continue
                sections['tissue'][f.name] = (default[0],) * n_layers
        cfg = cls(
            **sections[''],
            needle=NeedleConfig(**sections['needle']),
            servo=ServoConfig(**sections['servo']),
            encoder=EncoderConfig(**sections['encoder']),
            sensor=ForceSensorConfig(**sections['sensor']),
            tissue=TissueConfig(**sections['tissue']),
            profile=ProfileConfig(**sections['profile']),
            command=CommandConfig(**sections['command']),
        )
        cfg.validate()
        return cfg

    def with_parameters(self, params: Mapping[str, Any]) -> SimConfig:
        """Return a copy with some parameters changed (validated like from_parameters)."""
        return SimConfig.from_parameters({**self.to_parameters(), **_flat_parameters(params)})

    def to_parameters(self) -> dict[str, Any]:
        """Flat dotted parameter dictionary (round-trips through :meth:`from_parameters`)."""
        objs = {'': self, 'needle': self.needle, 'servo': self.servo, 'encoder': self.encoder,
                'sensor': self.sensor, 'tissue': self.tissue, 'profile': self.profile,
                'command': self.command}
        out: dict[str, Any] = {}
        for name, spec in SPECS.items():
            value = getattr(objs[spec.section], spec.attr)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def validate(self) -> None:
        """Cross-parameter checks.

        Raises:
            SimConfigError: inconsistent parameters.

        """
        t = self.tissue
        d = t.layer_depths
        if d[0] != 0.0:
            raise SimConfigError(
                f'tissue.layer_depths={list(d)}: the first layer must start at 0 (the surface)')
        if any(b <= a for a, b in zip(d, d[1:], strict=False)) or d[-1] >= t.thickness:
            raise SimConfigError(
                f'tissue.layer_depths={list(d)}: must be increasing depths in '
                f'[0, tissue.thickness = {t.thickness:g})')
        for i, (ms, mc) in enumerate(zip(t.mu_s, t.mu_c, strict=True)):
            if mc > ms:
                raise SimConfigError(
                    f'tissue.mu_c={mc:g}: must be in [0, tissue.mu_s = {ms:g}] (layer {i})')
        lid = t.reference_length
        minimum = 2 * t.ramp_width if t.load_profile == 'isosceles' else t.ramp_width
        if lid <= minimum:
            raise SimConfigError(
                f'tissue.reference_length={lid:g}: must be in ({minimum:g}, 1] (longer than '
                'the load ramps)')
        for j in range(5):
            lo, hi = self.servo.position_min[j], self.servo.position_max[j]
            if lo >= hi:
                raise SimConfigError(
                    f'robot.position_min={lo:g}: must be < robot.position_max = {hi:g} '
                    f"(joint '{JOINT_NAMES[j]}')")
        if self.profile.spin != 'none' and self.profile.name not in SPIN_PROFILES:
            raise SimConfigError(
                f"profile.spin='{self.profile.spin}': only the profiles {list(SPIN_PROFILES)} "
                f"take a spin (profile is '{self.profile.name}'); use profile.spin: none")
        if self.profile.name == 'waypoints' and not self.profile.file:
            raise SimConfigError(
                "profile.file='': must be a CSV or YAML waypoint file (profile 'waypoints' "
                'needs one)')
        if t.thickness / self.elements > 0.01:
            raise SimConfigError(
                f'elements={self.elements}: must be >= {math.ceil(t.thickness / 0.01)} '
                '(elements of at most 10 mm)')


def _flat_parameters(params: Mapping[str, Any]) -> dict[str, Any]:
    """Flat dotted names (aliases resolved) of nested parameters.

    A ROS parameter file's wrapper ``{node: {ros__parameters: {...}}}`` is stripped.
    """
    if len(params) == 1:
        (_, value), = params.items()
        if isinstance(value, Mapping) and 'ros__parameters' in value:
            params = value['ros__parameters']
    return {_ALIASES.get(k, k): v for k, v in _flatten(params).items()}


def load_preset(name_or_path: str | Path) -> dict[str, Any]:
    """Read a preset (a name from PRESET_NAMES or a YAML path) as a flat parameter dict.

    Raises:
        SimConfigError: unknown preset name or unreadable file.

    """
    path = Path(name_or_path)
    if not path.suffix:
        path = CONFIG_DIR / f'{name_or_path}.yaml'
    if not path.is_file():
        raise SimConfigError(
            f'preset={str(name_or_path)!r}: must be one of '
            + ', '.join(repr(n) for n in PRESET_NAMES) + ' or a YAML file path')
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, Mapping):
        raise SimConfigError(f'preset={str(path)!r}: must be a YAML mapping of parameters')
    return _flat_parameters(data)


def replace_config(config: SimConfig, **changes: Any) -> SimConfig:
    """``dataclasses.replace`` followed by validation."""
    cfg = replace(config, **changes)
    cfg.validate()
    return cfg
