"""The simulator: configuration from (ROS-style) parameters and the allocation-free 1 kHz step.

Each step (``dt``, default 1 ms = the joint-state rate):

1. the joint servos (:mod:`robot`) track the profile command; the insertion joint feels the
   previous step's needle-tissue interaction force (the reflected motor inertia makes this
   explicit coupling stable);
2. the tissue (:mod:`tissue`) is advanced with the new needle position and velocity: boundary
   deformation / rupture (SLS), cutting at the crack front, tip-zone relaxation, contact weights,
   implicit tissue-body velocities and the exact per-element bristle update;
3. the F/T sensor produces its 1 kHz reading; every ``wrench_decimation``-th step (200 Hz) is a
   wrench sample (``wrench_due``);
4. encoders, tip pose and the truth record are written into one preallocated output array
   (``joint_positions``, ``wrench``, ``tip_pose`` and ``truth`` are views of it).

The whole step runs in one numba kernel; noise comes from a ``numpy.random.Generator`` seeded by
``seed`` in blocks, so equal seeds and parameters give bit-identical outputs.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml
from numba import njit

from needle_robot_sim import robot as rb
from needle_robot_sim import tissue as ts
from needle_robot_sim.kinematics import JOINT_NAMES, tip_pose_into
from needle_robot_sim.profiles import (
    PROFILE_NAMES,
    ProfileConfig,
    ProfileError,
    Trajectory,
    build_profile,
)
from needle_robot_sim.robot import (
    EncoderConfig,
    ForceSensorConfig,
    NeedleConfig,
    ServoConfig,
)
from needle_robot_sim.tissue import LOAD_PROFILES, TissueConfig

__all__ = [
    'JOINT_NAMES',
    'PRESET_NAMES',
    'TRUTH_FIELDS',
    'SimConfig',
    'SimConfigError',
    'Simulator',
    'TipPose',
    'Truth',
    'load_preset',
    'parameter_names',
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

#: Truth fields: InsertionTruth's fields (without header), then extras.
TRUTH_FIELDS: tuple[str, ...] = (
    'tip_depth', 'needle_velocity', 'needle_acceleration', 'tissue_velocity',
    'relative_velocity', 'contact_length', 'friction_force', 'cutting_force', 'puncture_force',
    'interaction_force', 'inertial_force', 'phase', 'max_depth', 'layer', 'saturated',
    # extras (not in the message)
    'puncture_event', 'puncture_count', 'force_z_true', 'commanded_depth', 'time',
)
_INT_FIELDS = frozenset({'phase', 'layer', 'puncture_count'})
_BOOL_FIELDS = frozenset({'saturated', 'puncture_event'})

# output array layout
O_JOINTS, O_WRENCH, O_TIP, O_QUAT, O_TRUTH = 0, 5, 11, 14, 18
N_OUT = O_TRUTH + len(TRUTH_FIELDS)
(T_DEPTH, T_V, T_A, T_VT, T_VREL, T_L, T_FF, T_FC, T_FP, T_FINT, T_FIN, T_PHASE, T_AMAX,
 T_LAYER, T_SAT, T_EVENT, T_COUNT, T_FZ, T_CMD, T_TIME) = range(O_TRUTH, N_OUT)

# scalar parameter vector
(P_DT, P_SURF, P_THICK, P_RAMP, P_PLATEAU, P_LOADKIND, P_NB, P_NL, P_NE, P_H, P_MOTION,
 P_VSTOP, P_FRONT, P_TIPRELAX, P_MNEEDLE, P_OD, P_TANHALF, P_TANBEVEL, P_LENGTH, P_DALPHA,
 P_BPHI, P_BSIGF, P_BSIGT, P_FNOISE, P_TNOISE, P_FRANGE, P_TRANGE, P_FRES, P_TRES, P_LATFRAC,
 P_RCMX, P_RCMY, P_RCMZ, P_LUMPED, P_LAMBDA, P_LPLATEAU) = range(36)
N_P = 36
# scalar state vector
(S_AMAX, S_NEXTB, S_FSLS, S_XDEF, S_FTZ, S_XTZ, S_TZON, S_FINT, S_COUNT, S_RINGN) = range(10)
S_BIAS = 10  # 6 entries
S_ZLUMP = 16  # bristle state of the lumped Model III-B truth (tissue.friction_truth)
N_S = 17
# tissue-body rows
B_X, B_U, B_W, B_F, B_M, B_K, B_C = range(7)
NOISE_BLOCK = 4096


class SimConfigError(ValueError):
    """Invalid simulator configuration: names the parameter, the value and the allowed range."""


# ----------------------------------------------------------------------------- parameters
class _Spec(NamedTuple):
    section: str
    attr: str
    kind: str  # float, int, bool, str, vec5, vec3, layer
    lo: float
    hi: float
    choices: tuple[str, ...] = ()


_INF = math.inf
_SPECS: dict[str, _Spec] = {
    'seed': _Spec('', 'seed', 'int', 0, 2**63 - 1),
    'elements': _Spec('', 'elements', 'int', 200, 100000),
    'dt': _Spec('', 'dt', 'float', 1e-5, 1e-2),
    'wrench_decimation': _Spec('', 'wrench_decimation', 'int', 1, 10000),
    'exit_at_end': _Spec('', 'exit_at_end', 'bool', 0, 1),
    'needle.mass': _Spec('needle', 'mass', 'float', 1e-4, 10.0),
    'needle.outer_diameter': _Spec('needle', 'outer_diameter', 'float', 1e-5, 0.01),
    'needle.length': _Spec('needle', 'length', 'float', 0.01, 1.0),
    'needle.bevel_angle': _Spec('needle', 'bevel_angle', 'float', 1e-3, math.pi / 2),
    'needle.tip_type': _Spec('needle', 'tip_type', 'str', 0, 0, ('bevel', 'conical')),
    'robot.inertia': _Spec('servo', 'inertia', 'vec5', 1e-9, 1e4),
    'robot.damping': _Spec('servo', 'damping', 'vec5', 0.0, 1e6),
    'robot.kp': _Spec('servo', 'kp', 'vec5', 0.0, 1e9),
    'robot.ki': _Spec('servo', 'ki', 'vec5', 0.0, 1e11),
    'robot.kd': _Spec('servo', 'kd', 'vec5', 0.0, 1e7),
    'robot.effort_limit': _Spec('servo', 'effort_limit', 'vec5', 1e-6, 1e5),
    'robot.position_min': _Spec('servo', 'position_min', 'vec5', -100.0, 100.0),
    'robot.position_max': _Spec('servo', 'position_max', 'vec5', -100.0, 100.0),
    'robot.feedforward': _Spec('servo', 'feedforward', 'float', 0.0, 2.0),
    'robot.derivative_cutoff': _Spec('servo', 'derivative_cutoff', 'float', 1.0, 1e5),
    'robot.rcm_position': _Spec('', 'rcm_position', 'vec3', -10.0, 10.0),
    'encoder.resolution': _Spec('encoder', 'resolution', 'vec5', 0.0, 1.0),
    'ft.force_resolution': _Spec('sensor', 'force_resolution', 'float', 0.0, 1.0),
    'ft.torque_resolution': _Spec('sensor', 'torque_resolution', 'float', 0.0, 1.0),
    'ft.force_noise_std': _Spec('sensor', 'force_noise_std', 'float', 0.0, 10.0),
    'ft.torque_noise_std': _Spec('sensor', 'torque_noise_std', 'float', 0.0, 1.0),
    'ft.bias_std': _Spec('sensor', 'bias_std', 'float', 0.0, 10.0),
    'ft.bias_time_constant': _Spec('sensor', 'bias_time_constant', 'float', 0.0, 1e6),
    'ft.force_range': _Spec('sensor', 'force_range', 'float', 1e-3, 1e4),
    'ft.torque_range': _Spec('sensor', 'torque_range', 'float', 1e-5, 1e3),
    'ft.filter_window': _Spec('sensor', 'filter_window', 'int', 1, 1000),
    'ft.lateral_fraction': _Spec('sensor', 'lateral_fraction', 'float', 0.0, 1.0),
    'tissue.thickness': _Spec('tissue', 'thickness', 'float', 1e-3, 1.0),
    'tissue.surface_offset': _Spec('tissue', 'surface_offset', 'float', -1.0, 1.0),
    'tissue.load_profile': _Spec('tissue', 'load_profile', 'str', 0, 0,
                                 tuple(LOAD_PROFILES)),
    'tissue.ramp_width': _Spec('tissue', 'ramp_width', 'float', 1e-5, 0.1),
    'tissue.reference_length': _Spec('tissue', 'reference_length', 'float', 1e-3, 1.0),
    'tissue.bodies': _Spec('tissue', 'bodies', 'int', 1, 50),
    'tissue.mass': _Spec('tissue', 'mass', 'float', 0.0, 100.0),
    'tissue.stiffness': _Spec('tissue', 'stiffness', 'float', 1e-3, 1e7),
    'tissue.damping': _Spec('tissue', 'damping', 'float', 0.0, 1e6),
    'tissue.motion': _Spec('tissue', 'motion', 'bool', 0, 1),
    'tissue.stop_velocity': _Spec('tissue', 'stop_velocity', 'float', 0.0, 0.1),
    'tissue.front_tolerance': _Spec('tissue', 'front_tolerance', 'float', 0.0, 0.01),
    'tissue.tip_relaxation': _Spec('tissue', 'tip_relaxation', 'bool', 0, 1),
    'tissue.friction_truth': _Spec('tissue', 'friction_truth', 'str', 0, 0,
                                   ts.FRICTION_TRUTHS),
    'tissue.lumped_lambda': _Spec('tissue', 'lumped_lambda', 'float', 0.5, 5.0),
    'tissue.layer_depths': _Spec('tissue', 'layer_depths', 'layer', 0.0, 1.0),
    'tissue.sigma0': _Spec('tissue', 'sigma0', 'layer', 1e-3, 1e9),
    'tissue.sigma1': _Spec('tissue', 'sigma1', 'layer', 0.0, 1e7),
    'tissue.sigma2': _Spec('tissue', 'sigma2', 'layer', -1e4, 1e5),
    'tissue.mu_s': _Spec('tissue', 'mu_s', 'layer', 1e-6, 1e3),
    'tissue.mu_c': _Spec('tissue', 'mu_c', 'layer', 1e-6, 1e3),
    'tissue.alpha': _Spec('tissue', 'alpha', 'layer', 0.0, 1e5),
    'tissue.load_scale': _Spec('tissue', 'load_scale', 'layer', 0.0, 1e3),
    'tissue.puncture_force': _Spec('tissue', 'puncture_force', 'layer', 0.0, 1e3),
    'tissue.mu1': _Spec('tissue', 'mu1', 'layer', 1e-6, 1e7),
    'tissue.mu2': _Spec('tissue', 'mu2', 'layer', 1e-6, 1e7),
    'tissue.eta': _Spec('tissue', 'eta', 'layer', 1e-6, 1e7),
    'tissue.cutting_et': _Spec('tissue', 'cutting_et', 'layer', 0.0, 1e12),
    'tissue.cutting_er': _Spec('tissue', 'cutting_er', 'layer', 1e-6, 1e9),
    'tissue.cutting_b1': _Spec('tissue', 'cutting_b1', 'layer', 0.0, 1e6),
    'tissue.cutting_b2': _Spec('tissue', 'cutting_b2', 'layer', -1.0, 1.0),
    'tissue.cutting_b3': _Spec('tissue', 'cutting_b3', 'layer', 1e-9, 1e15),
    'profile': _Spec('profile', 'name', 'str', 0, 0, PROFILE_NAMES),
    'profile.frequency': _Spec('profile', 'frequency', 'float', 1e-3, 10.0),
    'profile.amplitude': _Spec('profile', 'amplitude', 'float', 0.0, 0.2),
    'profile.cycles': _Spec('profile', 'cycles', 'float', 0.1, 1000.0),
    'profile.ramp_time': _Spec('profile', 'ramp_time', 'float', 0.0, 100.0),
    'profile.outside_distance': _Spec('profile', 'outside_distance', 'float', 0.0, 0.5),
    'profile.sequence': _Spec('profile', 'sequence', 'str', 0, 0, ('solid', 'dashed')),
    'profile.start_depth': _Spec('profile', 'start_depth', 'nanfloat', -0.5, 0.5),
    'profile.speed': _Spec('profile', 'speed', 'float', 1e-6, 1.0),
    'profile.acceleration': _Spec('profile', 'acceleration', 'float', 1e-4, 100.0),
    'profile.depth': _Spec('profile', 'depth', 'float', -0.5, 0.5),
    'profile.hold_time': _Spec('profile', 'hold_time', 'float', 0.0, 3600.0),
    'profile.retract': _Spec('profile', 'retract', 'bool', 0, 1),
    'profile.settle_time': _Spec('profile', 'settle_time', 'float', 0.0, 3600.0),
    'profile.end_time': _Spec('profile', 'end_time', 'float', 0.0, 3600.0),
    'profile.step_depth': _Spec('profile', 'step_depth', 'float', 1e-5, 0.5),
    'profile.steps': _Spec('profile', 'steps', 'int', 1, 1000),
    'profile.rotation_angle': _Spec('profile', 'rotation_angle', 'float', -20.0, 20.0),
    'profile.rotation_speed': _Spec('profile', 'rotation_speed', 'float', 1e-3, 100.0),
    'profile.pause_time': _Spec('profile', 'pause_time', 'float', 0.0, 3600.0),
    'profile.v0': _Spec('profile', 'v0', 'float', 1e-6, 1.0),
    'profile.modulation_amplitude': _Spec('profile', 'modulation_amplitude', 'float', 0.0, 0.1),
    'profile.modulation_frequency': _Spec('profile', 'modulation_frequency', 'float', 0.0,
                                          100.0),
    'profile.travel': _Spec('profile', 'travel', 'float', 1e-4, 0.5),
    'profile.file': _Spec('profile', 'file', 'str', 0, 0),
    'profile.interpolation': _Spec('profile', 'interpolation', 'str', 0, 0, ('linear', 'pchip')),
    'profile.yaw': _Spec('profile', 'yaw', 'float', -math.pi, math.pi),
    'profile.pitch': _Spec('profile', 'pitch', 'float', -math.pi, math.pi),
}
_ALIASES = {'profile.name': 'profile'}
#: Parameters the ROS node may carry that the core ignores.
_IGNORED = ('use_sim_time', 'preset', 'qos_overrides', 'start_type_description_service')


def parameter_names() -> tuple[str, ...]:
    """All flat parameter names the core understands."""
    return tuple(_SPECS)


def _flatten(data: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _range_text(spec: _Spec) -> str:
    if spec.choices:
        return f'one of {list(spec.choices)}'
    if spec.kind == 'bool':
        return 'true or false'
    return f'[{spec.lo:g}, {spec.hi:g}]'


def _coerce(name: str, spec: _Spec, value: Any, n_layers: int) -> Any:
    def bad(detail: str = '') -> SimConfigError:
        extra = f' ({detail})' if detail else ''
        return SimConfigError(
            f"parameter '{name}': invalid value {value!r}{extra}; allowed {_range_text(spec)}")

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
        needle, servo, encoder, sensor, tissue, profile: sub-configurations.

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
        flat = _flatten(_unwrap(params))
        flat = {_ALIASES.get(k, k): v for k, v in flat.items()}
        unknown = [k for k in flat if k not in _SPECS and not k.startswith(_IGNORED)]
        if unknown and strict:
            raise SimConfigError(
                f"unknown parameter(s) {sorted(unknown)}; known: see parameter_names()")
        depths = flat.get('tissue.layer_depths', TissueConfig.layer_depths)
        if isinstance(depths, (int, float)):
            depths = [depths]
        n_layers = len(depths) if isinstance(depths, (list, tuple)) and depths else 1
        sections: dict[str, dict[str, Any]] = {
            s: {} for s in ('', 'needle', 'servo', 'encoder', 'sensor', 'tissue', 'profile')}
        for name, spec in _SPECS.items():
            if name in flat:
                sections[spec.section][spec.attr] = _coerce(name, spec, flat[name], n_layers)
        tissue_defaults = TissueConfig()
        for f in fields(TissueConfig):  # broadcast single-layer defaults to the layer count
            layer_spec = _SPECS.get(f'tissue.{f.name}')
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
        )
        cfg.validate()
        return cfg

    def with_parameters(self, params: Mapping[str, Any]) -> SimConfig:
        """Return a copy with some parameters changed (validated like from_parameters)."""
        return SimConfig.from_parameters({**self.to_parameters(), **_flatten(_unwrap(params))})

    def to_parameters(self) -> dict[str, Any]:
        """Flat dotted parameter dictionary (round-trips through :meth:`from_parameters`)."""
        objs = {'': self, 'needle': self.needle, 'servo': self.servo, 'encoder': self.encoder,
                'sensor': self.sensor, 'tissue': self.tissue, 'profile': self.profile}
        out: dict[str, Any] = {}
        for name, spec in _SPECS.items():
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
                f"parameter 'tissue.layer_depths': invalid value {list(d)}; the first layer "
                'must start at 0 (the surface)')
        if any(b <= a for a, b in zip(d, d[1:], strict=False)) or d[-1] >= t.thickness:
            raise SimConfigError(
                f"parameter 'tissue.layer_depths': invalid value {list(d)}; allowed increasing "
                f'depths in [0, tissue.thickness = {t.thickness:g})')
        for i, (ms, mc) in enumerate(zip(t.mu_s, t.mu_c, strict=True)):
            if mc > ms:
                raise SimConfigError(
                    f"parameter 'tissue.mu_c': invalid value {mc:g} (layer {i}); allowed "
                    f'[0, tissue.mu_s = {ms:g}]')
        lid = t.reference_length
        minimum = 2 * t.ramp_width if t.load_profile == 'isosceles' else t.ramp_width
        if lid <= minimum:
            raise SimConfigError(
                f"parameter 'tissue.reference_length': invalid value {lid:g}; allowed "
                f'({minimum:g}, 1] (longer than the load ramps)')
        for j in range(5):
            lo, hi = self.servo.position_min[j], self.servo.position_max[j]
            if lo >= hi:
                raise SimConfigError(
                    f"parameter 'robot.position_min': invalid value {lo:g} for joint "
                    f"'{JOINT_NAMES[j]}'; allowed below robot.position_max = {hi:g}")
        if self.profile.name == 'waypoints' and not self.profile.file:
            raise SimConfigError(
                "parameter 'profile.file': invalid value ''; allowed a CSV or YAML waypoint "
                "file path (required by profile 'waypoints')")
        if t.thickness / self.elements > 0.01:
            raise SimConfigError(
                f"parameter 'elements': invalid value {self.elements}; allowed >= "
                f'{math.ceil(t.thickness / 0.01)} (elements of at most 10 mm)')


def _unwrap(params: Mapping[str, Any]) -> Mapping[str, Any]:
    """Strip a ROS parameter-file wrapper ``{node: {ros__parameters: {...}}}``."""
    if len(params) == 1:
        (key, value), = params.items()
        if isinstance(value, Mapping) and 'ros__parameters' in value:
            return value['ros__parameters']
    return params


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
            f"parameter 'preset': invalid value {str(name_or_path)!r}; allowed one of "
            f'{list(PRESET_NAMES)} or a YAML file path')
    data = yaml.safe_load(path.read_text()) or {}
    if not isinstance(data, Mapping):
        raise SimConfigError(f"parameter 'preset': {str(path)!r} is not a YAML mapping")
    if len(data) == 1:
        (_, inner), = data.items()
        if isinstance(inner, Mapping) and 'ros__parameters' in inner:
            data = inner['ros__parameters']
    flat = _flatten(data)
    return {_ALIASES.get(k, k): v for k, v in flat.items()}


# ----------------------------------------------------------------------------- kernel
@njit(cache=True)
def _run_block(
    k0: int, n: int, s: np.ndarray, joints: np.ndarray, servo: np.ndarray, elem: np.ndarray,
    elem_idx: np.ndarray, bodies: np.ndarray, groups: np.ndarray, lp: np.ndarray,
    p: np.ndarray, cmd: np.ndarray, noise: np.ndarray, ring: np.ndarray, out: np.ndarray,
    rec: np.ndarray, work: np.ndarray, scratch: np.ndarray,
) -> None:
    dt = p[P_DT]
    n_cmd = cmd.shape[0]
    nl = int(p[P_NL])
    nb = int(p[P_NB])
    ne = int(p[P_NE])
    h = p[P_H]
    thick = p[P_THICK]
    vstop = p[P_VSTOP]
    m_needle = p[P_MNEEDLE]
    acc = scratch[0:5]
    ext = scratch[5:10]
    true_w = scratch[10:16]
    rcm = scratch[16:19]
    for i in range(n):
        k = k0 + i
        kc = min(k, n_cmd - 1)
        kn = min(k + 1, n_cmd - 1)
        for j in range(5):
            acc[j] = (cmd[kn, 5 + j] - cmd[kc, 5 + j]) / dt
            ext[j] = 0.0
        ext[2] = s[S_FINT]
        rb.servo_step(joints, servo, cmd[kc, 0:5], cmd[kc, 5:10], acc, ext, p[P_DALPHA], dt)
        v = joints[rb.J_V, 2]
        a_needle = joints[rb.J_A, 2]
        d = joints[rb.J_Q, 2] - p[P_SURF]

        # ---- tip position in tissue material coordinates
        idx = int(min(max(d, 0.0), thick * (1.0 - 1e-12)) / h)
        idx = min(max(idx, 0), ne - 1)
        tb = elem_idx[1, idx]
        dm = d - bodies[B_X, tb]
        vrel_tip = v - bodies[B_U, tb]

        # ---- boundary deformation and rupture (SLS, 004 eq. 1)
        nextb = int(s[S_NEXTB])
        event = 0.0
        deforming = False
        b_next = lp[nextb, ts.L_DEPTH] if nextb < nl else 1e9
        if nextb < nl and dm > b_next:
            x_new = dm - b_next
            f = ts.sls_step(s[S_FSLS], s[S_XDEF], x_new, lp[nextb, ts.L_MU1],
                            lp[nextb, ts.L_MU2], lp[nextb, ts.L_ETA], dt)
            s[S_FSLS] = max(f, 0.0)
            s[S_XDEF] = x_new
            deforming = True
            if s[S_FSLS] >= lp[nextb, ts.L_PUNCTURE]:
                nextb += 1
                s[S_NEXTB] = nextb
                s[S_FSLS] = 0.0
                s[S_XDEF] = 0.0
                s[S_AMAX] = max(s[S_AMAX], dm)
                s[S_COUNT] += 1.0
                event = 1.0
                deforming = False
                b_next = lp[nextb, ts.L_DEPTH] if nextb < nl else 1e9
        else:
            s[S_FSLS] = 0.0
            s[S_XDEF] = 0.0
        contact_end = min(dm, b_next, thick)
        if contact_end < 0.0:
            contact_end = 0.0
        in_tissue = nextb >= 1 and dm > 0.0 and dm < thick
        pos = min(max(contact_end, 0.0), thick)
        tip_layer = 0
        for lyr in range(nl):
            if lp[lyr, ts.L_DEPTH] <= pos:
                tip_layer = lyr

        # ---- cutting at the crack front (004 eq. 31) and tip-zone relaxation
        f_cut = 0.0
        front = in_tissue and (not deforming) and dm >= s[S_AMAX] - p[P_FRONT]
        mu1 = lp[tip_layer, ts.L_MU1]
        mu2 = lp[tip_layer, ts.L_MU2]
        if front and dm > s[S_AMAX] and vrel_tip > vstop:  # advancing into uncut tissue
            f_cut = ts.cutting_force_kernel(dm - lp[tip_layer, ts.L_DEPTH], lp, tip_layer,
                                            p[P_TANHALF], p[P_OD])
            s[S_AMAX] = max(s[S_AMAX], dm)
            s[S_FTZ] = f_cut
            s[S_XTZ] = f_cut / (mu1 + mu2)
            s[S_TZON] = 1.0
        elif front and s[S_TZON] > 0.0 and p[P_TIPRELAX] > 0.0:
            # the tip still presses the crack front (within front_tolerance: servo dither of
            # a few encoder counts does not unload it): the tip-zone force relaxes (SLS)
            f_inf = mu2 * s[S_XTZ]
            s[S_FTZ] = f_inf + (s[S_FTZ] - f_inf) * math.exp(
                -dt * mu1 / lp[tip_layer, ts.L_ETA])
        else:
            s[S_FTZ] = 0.0
            s[S_TZON] = 0.0
        f_tipzone = s[S_FTZ] if f_cut == 0.0 else 0.0
        f_punct = s[S_FSLS] + f_tipzone

        # ---- contact weights (trapezoidal load, 002 Fig. 3) and group sums
        for g in range(groups.shape[0]):
            groups[g, 0] = 0.0
            groups[g, 1] = 0.0
            groups[g, 4] = 0.0
        contact_len = 0.0
        for e in range(ne):
            lo = e * h
            cov = contact_end - lo
            if cov > h:
                cov = h
            w = 0.0
            if cov > 0.0:
                w = ts.load_intensity(lo + 0.5 * cov, contact_end, p[P_RAMP],
                                      int(p[P_LOADKIND]), p[P_PLATEAU])
                w *= cov * lp[elem_idx[2, e], ts.L_LOAD]
                contact_len += cov
            if w > 0.0:
                if elem[2, e] == 0.0:  # a new element joins the contact with z = 0
                    elem[0, e] = 0.0
                    elem[2, e] = 1.0
                g = elem_idx[0, e]
                groups[g, 0] += w
                groups[g, 4] += w * elem[0, e]
            else:
                elem[0, e] = 0.0
                elem[2, e] = 0.0
            elem[1, e] = w

        # ---- bristles travel with the shaft (002: z(0) = 0 where shaft enters the contact):
        # first-order upwind transport of z by the previous step's v_rel, inflow z = 0 at the
        # entry face (inserting) or at the contact end (retracting). In steady sliding on a
        # uniform load it reproduces Model I's leading-edge deficit exactly (002 eq. 9).
        for e in range(ne - 1, -1, -1):
            if elem[2, e] > 0.0:
                cr = (v - bodies[B_U, elem_idx[1, e]]) * dt / h
                if cr > 0.0:
                    upstream = elem[0, e - 1] if e > 0 else 0.0
                    elem[0, e] -= min(cr, 1.0) * (elem[0, e] - upstream)
        for e in range(ne):
            if elem[2, e] > 0.0:
                cr = (v - bodies[B_U, elem_idx[1, e]]) * dt / h
                if cr < 0.0:
                    upstream = elem[0, e + 1] if e + 1 < ne else 0.0
                    elem[0, e] -= min(-cr, 1.0) * (elem[0, e] - upstream)

        for e in range(ne):
            if elem[1, e] > 0.0:
                groups[elem_idx[0, e], 1] += elem[1, e] * elem[0, e]

        # ---- tissue bodies (implicit, math.md numerical trap) and friction
        f_fric = 0.0
        w_tot = 0.0
        wu = 0.0
        for b in range(nb):
            w_b = 0.0
            for lyr in range(nl):
                w_b += groups[b * nl + lyr, 0]
            f_ext = f_cut + f_tipzone if b == tb else 0.0
            m_b = bodies[B_M, b]
            k_b = bodies[B_K, b]
            c_b = bodies[B_C, b]
            x_old = bodies[B_X, b]
            u_old = bodies[B_U, b]
            if p[P_MOTION] == 0.0:
                u = 0.0
            elif w_b == 0.0:
                u = (m_b * u_old / dt - k_b * x_old + f_ext) / (m_b / dt + k_b * dt + c_b)
            else:
                u = ts.solve_body(v, x_old, u_old, m_b, k_b, c_b, f_ext, b, nl, groups, lp, dt)
            bodies[B_U, b] = u
            bodies[B_X, b] = x_old + u * dt
            f_b = 0.0
            for lyr in range(nl):
                g = b * nl + lyr
                if groups[g, 0] > 0.0:
                    f, aa, ee = ts.group_friction(v - u, groups[g, 0], groups[g, 1],
                                                  groups[g, 4], lp, lyr, dt)
                    groups[g, 2] = aa
                    groups[g, 3] = ee
                    f_b += f
            bodies[B_W, b] = w_b
            bodies[B_F, b] = f_b
            f_fric += f_b
            w_tot += w_b
            wu += w_b * u
        for e in range(ne):  # exact bristle update per element (math.md)
            if elem[1, e] > 0.0:
                g = elem_idx[0, e]
                elem[0, e] = groups[g, 2] + groups[g, 3] * elem[0, e]
        v_tissue = wu / w_tot if w_tot > 0.0 else 0.0
        if p[P_LUMPED] > 0.0:  # tissue.friction_truth: lumped_iii_b (identifiability tests)
            s[S_ZLUMP], f_fric = ts.lumped_iii_b_step(
                s[S_ZLUMP], v - v_tissue, dt, contact_len, lp, p[P_LAMBDA], p[P_RAMP],
                p[P_LPLATEAU])
        f_int = f_fric + f_cut + f_punct
        s[S_FINT] = f_int
        f_inertia = m_needle * a_needle

        # ---- phase (needle_msgs/CuttingForce PHASE_*)
        if deforming:
            phase = 1.0
        elif f_cut > 0.0:
            phase = 2.0
        elif contact_len > 0.0 or in_tissue:
            if v > vstop:
                phase = 3.0
            elif v < -vstop:
                phase = 4.0
            else:
                phase = 5.0
        else:
            phase = 0.0

        # ---- F/T sensor (1 kHz), moving average, wrench
        f_lat = p[P_LATFRAC] * p[P_TANBEVEL] * (f_cut + f_punct)
        th = joints[rb.J_Q, 3]
        true_w[0] = f_lat * math.cos(th)
        true_w[1] = f_lat * math.sin(th)
        true_w[2] = f_int + f_inertia
        true_w[3] = -p[P_LENGTH] * true_w[1]
        true_w[4] = p[P_LENGTH] * true_w[0]
        true_w[5] = 0.0
        row = k % noise.shape[0]
        win = ring.shape[0]
        slot = k % win
        saturated = 0.0
        for c in range(6):
            if c < 3:
                r, sat = rb.sensor_channel(true_w[c], s[S_BIAS:S_BIAS + 6], c, p[P_BPHI],
                                           p[P_BSIGF], p[P_FNOISE], p[P_FRANGE], p[P_FRES],
                                           noise[row, c], noise[row, 6 + c])
            else:
                r, sat = rb.sensor_channel(true_w[c], s[S_BIAS:S_BIAS + 6], c, p[P_BPHI],
                                           p[P_BSIGT], p[P_TNOISE], p[P_TRANGE], p[P_TRES],
                                           noise[row, c], noise[row, 6 + c])
            if sat and c == 2:
                saturated = 1.0
            ring[slot, c] = r
        s[S_RINGN] = min(s[S_RINGN] + 1.0, win)
        nfill = int(s[S_RINGN])
        for c in range(6):
            acc_sum = 0.0
            for q in range(nfill):
                acc_sum += ring[(slot - q) % win, c]
            out[O_WRENCH + c] = acc_sum / nfill

        # ---- outputs
        for j in range(5):
            out[O_JOINTS + j] = joints[rb.J_ENC, j]
        tip_pose_into(joints[rb.J_Q, :], rcm, work, out[O_TIP:O_TIP + 3], out[O_QUAT:O_QUAT + 4])
        out[T_DEPTH] = d
        out[T_V] = v
        out[T_A] = a_needle
        out[T_VT] = v_tissue
        out[T_VREL] = v - v_tissue
        out[T_L] = contact_len
        out[T_FF] = f_fric
        out[T_FC] = f_cut
        out[T_FP] = f_punct
        out[T_FINT] = f_int
        out[T_FIN] = f_inertia
        out[T_PHASE] = phase
        out[T_AMAX] = s[S_AMAX]
        out[T_LAYER] = tip_layer + 1.0 if in_tissue else 0.0
        out[T_SAT] = saturated
        out[T_EVENT] = event
        out[T_COUNT] = s[S_COUNT]
        out[T_FZ] = f_int + f_inertia
        out[T_CMD] = cmd[kn, 2] - p[P_SURF]
        out[T_TIME] = (k + 1) * dt
        if rec.shape[0] > 0:
            rec[i, :] = out


# ----------------------------------------------------------------------------- public API
class TipPose(NamedTuple):
    """Tip pose views (updated in place every step).

    Attributes:
        position: tip position in the world frame [m] (3,).
        quaternion: tip orientation (x, y, z, w) (4,).

    """

    position: np.ndarray
    quaternion: np.ndarray


class Truth:
    """Live view of the ground-truth record (InsertionTruth fields plus extras).

    Attributes are read from the simulator's output array on access: ``tip_depth`` [m],
    ``needle_velocity`` [m/s], ``needle_acceleration`` [m/s^2], ``tissue_velocity`` [m/s],
    ``relative_velocity`` [m/s], ``contact_length`` [m], ``friction_force``, ``cutting_force``,
    ``puncture_force``, ``interaction_force``, ``inertial_force`` [N], ``phase`` (int, PHASE_*),
    ``max_depth`` [m], ``layer`` (int, 0 outside), ``saturated`` (bool); extras
    ``puncture_event`` (bool, a rupture this step), ``puncture_count`` (int), ``force_z_true``
    (noise-free force.z [N]), ``commanded_depth`` [m], ``time`` [s].
    """

    __slots__ = ('_out',)

    def __init__(self, out: np.ndarray) -> None:
        """Wrap the simulator's output array ``out``."""
        self._out = out

    def __getattr__(self, name: str) -> Any:
        """Read truth field ``name``."""
        try:
            i = TRUTH_FIELDS.index(name)
        except ValueError:
            raise AttributeError(name) from None
        value = float(self._out[O_TRUTH + i])
        if name in _INT_FIELDS:
            return int(value)
        if name in _BOOL_FIELDS:
            return value != 0.0
        return value

    @property
    def array(self) -> np.ndarray:
        """The truth values as a float array view in TRUTH_FIELDS order."""
        return self._out[O_TRUTH:]

    def as_dict(self) -> dict[str, Any]:
        """Snapshot of all fields."""
        return {name: getattr(self, name) for name in TRUTH_FIELDS}

    def __repr__(self) -> str:
        """Show all fields."""
        return f'Truth({self.as_dict()})'


class Recording(NamedTuple):
    """Per-step outputs of :meth:`Simulator.run` with ``record=True``.

    Attributes:
        time: step end times [s] (n,).
        joint_positions: encoder positions (n, 5).
        wrench: sensor wrench (n, 6) (force xyz, torque xyz; every step, decimate for 200 Hz).
        tip_position: (n, 3); tip_quaternion: (n, 4).
        truth: dict of TRUTH_FIELDS -> (n,) arrays.

    """

    time: np.ndarray
    joint_positions: np.ndarray
    wrench: np.ndarray
    tip_position: np.ndarray
    tip_quaternion: np.ndarray
    truth: dict[str, np.ndarray]


class Simulator:
    """The simulated robot, F/T sensor and tissue.

    Args:
        config: a :class:`SimConfig`, or a parameter mapping for :meth:`SimConfig.from_parameters`.

    Attributes:
        config: the configuration.
        duration: profile duration [s].
        dt: physics step [s].
        joint_positions: encoder positions (5,) in JOINT_NAMES order (view, updated in place).
        wrench: F/T reading (force xyz [N], torque xyz [N m]) (view).
        tip_pose: :class:`TipPose` views.
        truth: :class:`Truth` view.
        trajectory: the sampled profile.

    """

    def __init__(self, config: SimConfig | Mapping[str, Any]) -> None:
        """Build the simulator (see the class docstring)."""
        cfg = config if isinstance(config, SimConfig) else SimConfig.from_parameters(config)
        self.config = cfg
        self.dt = cfg.dt
        t = cfg.tissue
        try:
            self.trajectory: Trajectory = build_profile(
                cfg.profile, dt=cfg.dt, thickness=t.thickness, surface_offset=t.surface_offset)
        except ProfileError as exc:
            raise SimConfigError(str(exc)) from exc
        self.duration = self.trajectory.duration
        self._rng = np.random.Generator(np.random.PCG64(cfg.seed))
        self._build_arrays()
        self._out = np.zeros(N_OUT)
        self.joint_positions = self._out[O_JOINTS:O_JOINTS + 5]
        self.wrench = self._out[O_WRENCH:O_WRENCH + 6]
        self.tip_pose = TipPose(self._out[O_TIP:O_TIP + 3], self._out[O_QUAT:O_QUAT + 4])
        self.truth = Truth(self._out)
        self._no_rec = np.zeros((0, N_OUT))
        self._k = 0
        self._out[O_JOINTS:O_JOINTS + 5] = self._joints[rb.J_ENC]
        self._out[O_QUAT + 3] = 1.0

    # -- construction
    def _build_arrays(self) -> None:
        cfg = self.config
        t = cfg.tissue
        n = cfg.elements
        nl = t.n_layers
        nb = t.bodies
        h = t.thickness / n
        self._lp = t.layer_table()
        centres = (np.arange(n) + 0.5) * h
        layer = np.searchsorted(np.asarray(t.layer_depths), centres, side='right') - 1
        body = np.minimum((np.arange(n) * nb) // n, nb - 1)
        self._elem_idx = np.ascontiguousarray(
            np.vstack([body * nl + layer, body, layer]).astype(np.int64))
        self._elem = np.zeros((3, n))
        self._groups = np.zeros((nb * nl, 5))
        seg = np.bincount(body, minlength=nb) * h / t.thickness
        self._bodies = np.zeros((7, nb))
        self._bodies[B_M] = t.mass * seg
        self._bodies[B_K] = t.stiffness * seg
        self._bodies[B_C] = t.damping * seg
        kind = LOAD_PROFILES[t.load_profile]
        ndl = cfg.needle
        se = cfg.sensor
        p = np.zeros(N_P)
        p[P_DT] = cfg.dt
        p[P_SURF] = t.surface_offset
        p[P_THICK] = t.thickness
        p[P_RAMP] = t.ramp_width
        p[P_PLATEAU] = ts.plateau_intensity(t.reference_length, t.ramp_width, kind)
        p[P_LOADKIND] = kind
        p[P_NB], p[P_NL], p[P_NE], p[P_H] = nb, nl, n, h
        p[P_MOTION] = float(t.motion)
        p[P_VSTOP] = t.stop_velocity
        p[P_FRONT] = t.front_tolerance
        p[P_TIPRELAX] = float(t.tip_relaxation)
        p[P_MNEEDLE] = ndl.mass
        p[P_OD] = ndl.outer_diameter
        p[P_TANHALF] = math.tan(0.5 * ndl.bevel_angle)
        p[P_TANBEVEL] = math.tan(ndl.bevel_angle) if ndl.tip_type == 'bevel' else 0.0
        p[P_LENGTH] = ndl.length
        p[P_DALPHA] = 1.0 - math.exp(-2.0 * math.pi * cfg.servo.derivative_cutoff * cfg.dt)
        if se.bias_time_constant > 0.0:
            phi = math.exp(-cfg.dt / se.bias_time_constant)
            p[P_BPHI] = phi
            p[P_BSIGF] = se.bias_std * math.sqrt(1.0 - phi * phi)
        else:
            p[P_BPHI] = 1.0
            p[P_BSIGF] = se.bias_std * math.sqrt(cfg.dt)
        p[P_BSIGT] = p[P_BSIGF] * se.torque_range / se.force_range
        p[P_FNOISE], p[P_TNOISE] = se.force_noise_std, se.torque_noise_std
        p[P_FRANGE], p[P_TRANGE] = se.force_range, se.torque_range
        p[P_FRES], p[P_TRES] = se.force_resolution, se.torque_resolution
        p[P_LATFRAC] = se.lateral_fraction
        p[P_RCMX:P_RCMZ + 1] = cfg.rcm_position
        p[P_LUMPED] = float(t.friction_truth == 'lumped_iii_b')
        p[P_LAMBDA] = t.lumped_lambda
        p[P_LPLATEAU] = ts.plateau_intensity(t.reference_length, t.ramp_width,
                                             ts.LOAD_ISOSCELES)
        self._p = p
        # servo table; the needle assembly moves with the insertion carriage
        sv = cfg.servo
        servo = np.zeros((rb.N_SERVO_ROWS, 5))
        servo[rb.S_INERTIA] = sv.inertia
        servo[rb.S_INERTIA, 2] += ndl.mass
        servo[rb.S_DAMPING] = sv.damping
        servo[rb.S_KP], servo[rb.S_KI], servo[rb.S_KD] = sv.kp, sv.ki, sv.kd
        servo[rb.S_EFFORT] = sv.effort_limit
        servo[rb.S_QMIN], servo[rb.S_QMAX] = sv.position_min, sv.position_max
        servo[rb.S_FF] = sv.feedforward
        servo[rb.S_RES] = cfg.encoder.resolution
        self._servo = servo
        # commands: positions and velocities of the 5 joints
        tr = self.trajectory
        m = tr.depth.size
        cmd = np.zeros((m, 10))
        cmd[:, 0] = cfg.profile.yaw
        cmd[:, 1] = cfg.profile.pitch
        cmd[:, 2] = tr.depth + t.surface_offset
        cmd[:, 3] = tr.rotation
        if m > 1:
            cmd[:, 5:10] = np.gradient(cmd[:, 0:5], cfg.dt, axis=0)
        self._cmd = np.ascontiguousarray(cmd)
        joints = np.zeros((rb.N_JOINT_ROWS, 5))
        joints[rb.J_Q] = np.clip(cmd[0, 0:5], sv.position_min, sv.position_max)
        for j in range(5):
            joints[rb.J_ENC, j] = rb.quantize(joints[rb.J_Q, j], servo[rb.S_RES, j])
        joints[rb.J_ENC_PREV] = joints[rb.J_ENC]
        self._joints = joints
        # initial tissue state: existing track (pre-cut) and ruptured boundaries
        s = np.zeros(N_S)
        track = tr.initial_track_depth
        s[S_AMAX] = max(track, 0.0)
        if track > 0.0:
            s[S_NEXTB] = float(np.sum(np.asarray(t.layer_depths) < track))
        self._s = s
        self._noise = np.empty((NOISE_BLOCK, 12))
        self._ring = np.zeros((se.filter_window, 6))
        self._work = np.zeros((3, 3))
        self._scratch = np.zeros(19)
        self._scratch[16:19] = cfg.rcm_position

    # -- stepping
    @property
    def time(self) -> float:
        """Simulated time [s] at the end of the last step."""
        return self._k * self.dt

    @property
    def step_count(self) -> int:
        """Number of steps taken."""
        return self._k

    @property
    def wrench_due(self) -> bool:
        """True when the last step produced a wrench (200 Hz) sample."""
        return self._k > 0 and self._k % self.config.wrench_decimation == 0

    @property
    def done(self) -> bool:
        """True once the profile's duration has been simulated."""
        return self._k * self.dt >= self.duration - 1e-12

    @property
    def n_steps(self) -> int:
        """Number of steps in the profile's duration."""
        return int(round(self.duration / self.dt))

    def _advance(self, n: int, rec: np.ndarray) -> None:
        done = 0
        while done < n:
            k = self._k
            if k % NOISE_BLOCK == 0:
                self._rng.standard_normal(out=self._noise)
            chunk = min(n - done, NOISE_BLOCK - k % NOISE_BLOCK)
            target = rec[done:done + chunk] if rec.shape[0] else rec
            _run_block(k, chunk, self._s, self._joints, self._servo, self._elem,
                       self._elem_idx, self._bodies, self._groups, self._lp, self._p,
                       self._cmd, self._noise, self._ring, self._out, target, self._work,
                       self._scratch)
            self._k += chunk
            done += chunk

    def step(self) -> None:
        """Advance one physics step (1 ms by default)."""
        k = self._k
        if k % NOISE_BLOCK == 0:
            self._rng.standard_normal(out=self._noise)
        _run_block(k, 1, self._s, self._joints, self._servo, self._elem, self._elem_idx,
                   self._bodies, self._groups, self._lp, self._p, self._cmd, self._noise,
                   self._ring, self._out, self._no_rec, self._work, self._scratch)
        self._k = k + 1

    def run(self, n_steps: int | None = None, *, record: bool = False) -> Recording | None:
        """Advance ``n_steps`` steps (default: to the end of the profile).

        Args:
            n_steps: number of steps.
            record: return every step's outputs.

        Returns:
            A :class:`Recording` when ``record`` is True, else None.

        """
        if n_steps is None:
            n_steps = max(0, self.n_steps - self._k)
        rec = np.zeros((n_steps, N_OUT)) if record else self._no_rec
        self._advance(n_steps, rec)
        if not record:
            return None
        truth = {name: rec[:, O_TRUTH + i] for i, name in enumerate(TRUTH_FIELDS)}
        return Recording(rec[:, T_TIME], rec[:, O_JOINTS:O_JOINTS + 5],
                         rec[:, O_WRENCH:O_WRENCH + 6], rec[:, O_TIP:O_TIP + 3],
                         rec[:, O_QUAT:O_QUAT + 4], truth)

    def samples(self) -> Iterator[Simulator]:
        """Step to the end of the profile, yielding the simulator at each wrench sample."""
        while not self.done:
            self.step()
            if self.wrench_due:
                yield self


def replace_config(config: SimConfig, **changes: Any) -> SimConfig:
    """``dataclasses.replace`` followed by validation."""
    cfg = replace(config, **changes)
    cfg.validate()
    return cfg
