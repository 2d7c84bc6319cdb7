"""One bag's data made ready for identification (no rclpy): :class:`Recording` and its masks.

The joint positions go through the observer core (:func:`~..core.observer.run`, as the offline
path of ``process_bag`` does); at every wrench sample a recording holds the needle velocity
``v_f``, the slow-observer velocity ``v_s``, the acceleration estimate ``a``, the contact length
from the friction config's contact geometry (:class:`~..core.friction.ContactTracker`) and the
measured friction ``F_int = force.z - m*a`` (math.md, Conventions). The masks say which samples
are scored (the tip clear of fresh tissue), the cycles which samples make each stroke.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from needle_common.arrays import BoolArray, FloatArray

from ..core import friction, observer
from ..core.friction import ContactTracker
from ..core.friction_config import FrictionConfig
from ..core.observer_config import ObserverConfig
from .torque import spinning_rotation

__all__ = [
    'CUTTING_TOLERANCE',
    'IdentificationError',
    'LOW_RANGE_FRACTION',
    'MIN_SCORED_CONTACT',
    'MIN_SPEED',
    'MIN_STROKE',
    'MIN_TIP_FREE_SAMPLES',
    'Recording',
    'RmseRow',
    'TIP_CLEARANCE',
    'check_identification',
    'cutting_mask',
    'cycle_masks',
    'excitation_frequency',
    'make_recording',
    'rmse_row',
    'tip_free_mask',
    'tracked_geometry',
    'with_slow_gain',
    'zero_lag_velocity',
]


#: 002 Table 5: low range |v| <= 0.5 v_max.
LOW_RANGE_FRACTION = 0.5
#: Least motion an identification recording needs: stroke [m] and peak speed [m/s].
MIN_STROKE = 1e-3
MIN_SPEED = 1e-4
#: The tip counts as cutting once it is this far [m] beyond the deepest point reached before.
CUTTING_TOLERANCE = 2e-4
#: The tip is clear of the crack front this far [m] behind its deepest point (the front's
#: deformation lets go within ~0.4 mm on the porcine bags' retractions).
TIP_CLEARANCE = 1e-3
#: Shortest contact [m] scored by :func:`tip_free_mask` (the load ramp of the entry face).
MIN_SCORED_CONTACT = 5e-3
#: Fewest tip-free samples an insertion needs to be identified on them.
MIN_TIP_FREE_SAMPLES = 100


class IdentificationError(ValueError):
    """The data cannot be identified (no motion, cutting, no contact, too short)."""


@dataclass(frozen=True)
class Recording:
    """One bag's samples at the wrench stamps (SI).

    Attributes:
        name: Label (the bag's name).
        stamps: Wrench stamps [s].
        position: Insertion position [m].
        velocity_fast: v_f [m/s].
        velocity_slow: v_s [m/s] (the slow observer of ``observer_config``).
        acceleration: a [m/s^2].
        force_z: Wrench ``force.z`` [N].
        contact_length: L [m] from the friction config's contact geometry.
        mass: Needle mass m [kg] (cutting_estimator's ``mass``).
        joint_stamps: Joint-state stamps [s] (to re-run the observer).
        joint_positions: Joint positions (joint units).
        observer_config: The observer that produced the velocities.
        velocity_source: ``'slow'`` or ``'fast'``: which velocity drives the models.
        tip_free: Scored only where the tip is behind its deepest point (:func:`tip_free_mask`):
            the tip cuts fresh tissue somewhere in the recording (an insertion, or a calibration
            stroke that goes deeper than its start).
        rotation: ``needle_rotation`` [rad] at the stamps when the needle spins (the joint
            turns and the friction config's ``needle_radius > 0``), else None: the models run
            the spin (the 2-D bristle) only then.
        torque_z: Wrench ``torque.z`` [N m] at the stamps, the second output, when the needle
            spins (:mod:`.torque`); None: the force alone is fitted.

    """

    name: str
    stamps: FloatArray
    position: FloatArray
    velocity_fast: FloatArray
    velocity_slow: FloatArray
    acceleration: FloatArray
    force_z: FloatArray
    contact_length: FloatArray
    mass: float
    joint_stamps: FloatArray = field(repr=False)
    joint_positions: FloatArray = field(repr=False)
    observer_config: ObserverConfig = field(default_factory=ObserverConfig)
    velocity_source: str = 'slow'
    tip_free: bool = False
    rotation: FloatArray | None = field(default=None, repr=False)
    torque_z: FloatArray | None = field(default=None, repr=False)

    @property
    def velocity(self) -> FloatArray:
        """The velocity that drives the friction models [m/s]."""
        return self.velocity_slow if self.velocity_source == 'slow' else self.velocity_fast

    @property
    def measured_friction(self) -> FloatArray:
        """``F_int = force.z - m*a`` [N] (math.md, Conventions)."""
        return self.force_z - self.mass * self.acceleration

    @property
    def size(self) -> int:
        """Number of samples."""
        return int(self.stamps.shape[0])


def make_recording(name: str, joint_stamps: npt.ArrayLike, joint_positions: npt.ArrayLike,
                   wrench_stamps: npt.ArrayLike, force_z: npt.ArrayLike, *,
                   observer_config: ObserverConfig, friction_config: FrictionConfig,
                   mass: float, rotation: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
                   torque_z: npt.ArrayLike | None = None) -> Recording:
    """Run the observer over the joint samples and sample everything at the wrench stamps.

    The velocity is the one ``process_bag`` drives the model with (:func:`zero_lag_velocity`);
    the contact follows the config's geometry (``'detected'``: tracked from ``entry_position``,
    :func:`tracked_geometry`). ``rotation`` (the rotation joint's stamps [s] and positions
    [rad]) and ``torque_z`` (at the wrench stamps [N m]) are kept only when the needle spins
    (:attr:`Recording.rotation`).

    Raises:
        IdentificationError: No usable samples.

    """
    t_joint = np.asarray(joint_stamps, dtype=np.float64)
    q_joint = np.asarray(joint_positions, dtype=np.float64)
    t_wrench = np.asarray(wrench_stamps, dtype=np.float64)
    f_wrench = np.asarray(force_z, dtype=np.float64)
    vel = (observer.zero_lag if zero_lag_velocity(observer_config, friction_config)
           else observer.run)(t_joint, q_joint, observer_config)
    ok = vel.valid
    if int(ok.sum()) < 2:
        raise IdentificationError(f'{name}: fewer than two usable joint samples')
    t_ok = t_joint[ok]
    keep = (t_wrench >= t_ok[0]) & (t_wrench <= t_ok[-1]) & np.isfinite(f_wrench)
    if int(keep.sum()) < 10:
        raise IdentificationError(f'{name}: fewer than 10 wrench samples within the joint '
                                  'samples')
    stamps = t_wrench[keep]

    def at(values: FloatArray) -> FloatArray:
        return np.interp(stamps, t_ok, values[ok])

    position = at(vel.position)
    contact = ContactTracker(tracked_geometry(friction_config)).contact_lengths(position)
    turned = None
    if rotation is not None and np.size(rotation[0]) >= 2:
        t_rot, q_rot = (np.asarray(a, dtype=np.float64) for a in rotation)
        turned = spinning_rotation(np.interp(stamps, t_rot, q_rot), friction_config.needle_radius)
    torque = None
    if turned is not None and torque_z is not None:
        torque = np.asarray(torque_z, dtype=np.float64)[keep]
    return Recording(name, stamps, position, at(vel.velocity_fast), at(vel.velocity_slow),
                     at(vel.acceleration), f_wrench[keep], np.asarray(contact, dtype=np.float64),
                     float(mass), t_joint, q_joint, observer_config,
                     friction_config.source, rotation=turned, torque_z=torque)


def zero_lag_velocity(observer_config: ObserverConfig, friction_config: FrictionConfig) -> bool:
    """Whether the fit takes the zero-lag velocity (as process_bag runs the model).

    The suite's model (displacement-driven bristles) with ``offline_velocity: zero_lag``; the
    papers' models keep the live observers' velocity.
    """
    return (friction_config.drive == 'displacement'
            and observer_config.offline_velocity == 'zero_lag')


def tracked_geometry(config: FrictionConfig) -> FrictionConfig:
    """The contact geometry identify uses: ``'detected'`` becomes ``'tracked'``.

    Tracked from the config's ``entry_position`` (the tissue surface the user measured; the
    estimator detects it at run time, the identification needs it from the first sample).
    """
    if config.contact_mode != 'detected':
        return config
    return replace(config, contact_mode='tracked')


def with_slow_gain(recording: Recording, a1s: float) -> Recording:
    """The recording with v_s from a critically damped slow observer ``[a1s, a1s^2/4]``."""
    cfg = ObserverConfig.from_parameters({**recording.observer_config.to_parameters(),
                                          'slow_gains': [a1s, a1s * a1s / 4.0]})
    vel = observer.run(recording.joint_stamps, recording.joint_positions, cfg)
    ok = vel.valid
    slow = np.interp(recording.stamps, recording.joint_stamps[ok], vel.velocity_slow[ok])
    return replace(recording, velocity_slow=slow, observer_config=cfg)


# ------------------------------------------------------------------------------ input checks


def cutting_mask(recording: Recording, friction_config: FrictionConfig) -> BoolArray:
    """Samples where the tip advances into tissue it has not reached before (major cutting).

    Geometric, from what the robot knows: with the ``'tracked'`` contact geometry the tip is in
    the tissue while ``0 <= position - entry_position < tissue_thickness`` (or any depth >= 0
    when the thickness is 0), and it cuts while it advances beyond the deepest point reached
    earlier in the recording, i.e. it is at that deepest point (within :data:`CUTTING_TOLERANCE`,
    the encoder and servo dither) and beyond the first sample's depth (the track to there
    exists). ``'fixed'`` contact has no geometry: no sample is marked.
    """
    geometry = _track(recording, friction_config)
    if geometry is None:
        return np.zeros(recording.size, dtype=bool)
    depth, inside, reached = geometry
    at_front = depth >= reached - CUTTING_TOLERANCE
    beyond_start = depth > depth[0] + CUTTING_TOLERANCE
    return inside & at_front & beyond_start & (recording.velocity_fast > 0.0)


def tip_free_mask(recording: Recording, friction_config: FrictionConfig) -> BoolArray:
    """Samples whose interaction force is friction only, in a bag with cutting (insertions).

    With the contact geometry (``'tracked'`` or ``'detected'`` from ``entry_position``): the
    shaft is in the tissue and the tip at least :data:`TIP_CLEARANCE` behind the deepest point
    reached so far (it cuts nothing and no longer presses the crack front: the retraction), and
    the contact is longer than :data:`MIN_SCORED_CONTACT`. ``'fixed'`` contact: every sample.
    """
    geometry = _track(recording, friction_config)
    if geometry is None:
        return np.ones(recording.size, dtype=bool)
    depth, inside, reached = geometry
    behind = depth <= np.maximum(reached, depth) - TIP_CLEARANCE
    return inside & behind & (recording.contact_length > MIN_SCORED_CONTACT)


def _track(recording: Recording, friction_config: FrictionConfig
           ) -> tuple[FloatArray, BoolArray, FloatArray] | None:
    """(depth beyond the surface, tip inside the tissue, deepest depth before each sample)."""
    config = tracked_geometry(friction_config)
    if config.contact_mode != 'tracked':
        return None
    depth = recording.position - config.entry_position
    inside = depth >= 0.0
    if config.tissue_thickness > 0.0:
        inside &= depth < config.tissue_thickness
    reached = np.maximum.accumulate(np.concatenate([[depth[0]], depth[:-1]]))
    return depth, inside, reached


def check_identification(recording: Recording, friction_config: FrictionConfig, *,
                         tip_free: bool = False) -> None:
    """Refuse a recording that cannot identify friction.

    With ``tip_free`` (an insertion scored on :func:`tip_free_mask`, e.g. its retraction) the
    shaft may leave the tissue and the tip may cut elsewhere; at least
    :data:`MIN_TIP_FREE_SAMPLES` samples must be tip-free.

    Raises:
        IdentificationError: Without motion (stroke < 1 mm or peak speed < 0.1 mm/s), without a
            reversal, without contact (L = 0 somewhere), or with cutting (not ``tip_free``);
            too few tip-free samples (``tip_free``).

    """
    name = recording.name
    stroke = float(np.ptp(recording.position))
    speed = float(np.max(np.abs(recording.velocity_fast)))
    if stroke < MIN_STROKE or speed < MIN_SPEED:
        raise IdentificationError(
            f'{name}: no motion (stroke {stroke * 1e3:.3g} mm, peak speed {speed * 1e3:.3g} '
            f'mm/s; identification needs >= {MIN_STROKE * 1e3:g} mm and '
            f'{MIN_SPEED * 1e3:g} mm/s)')
    moving = np.abs(recording.velocity_fast) > 0.1 * speed
    signs = np.sign(recording.velocity_fast[moving])
    if not (np.any(signs > 0) and np.any(signs < 0)):
        raise IdentificationError(f'{name}: the needle never reverses; identification needs a '
                                  'back-and-forth (sinusoidal) motion')
    if tip_free:
        scored = int(tip_free_mask(recording, friction_config).sum())
        if scored < MIN_TIP_FREE_SAMPLES:
            raise IdentificationError(
                f'{name}: {scored} samples with the tip behind its deepest point (the '
                f'retraction); scoring the tip-free samples needs >= {MIN_TIP_FREE_SAMPLES}')
        return
    if np.any(recording.contact_length <= friction.MIN_CONTACT_LENGTH):
        raise IdentificationError(
            f'{name}: the shaft leaves the tissue (contact length 0 with the contact geometry '
            'of the parameter file); identification needs the needle through the tissue')
    cut = cutting_mask(recording, friction_config)
    if np.any(cut):
        first = float(recording.stamps[np.argmax(cut)])
        raise IdentificationError(
            f'{name}: cutting: the tip advances into fresh tissue at t = {first:.3f} s '
            f'({int(cut.sum())} samples); identification needs the needle through the tissue '
            'or along an existing track')


# --------------------------------------------------------------------------------- models


def _crossings(pos: FloatArray, *, upward: bool) -> npt.NDArray[np.int64]:
    """Indices where the position crosses its middle (up or down), with hysteresis.

    A crossing counts only after the needle was a quarter stroke on the other side, so encoder
    and servo dither at a rest on the middle does not make crossings.
    """
    sign = 1.0 if upward else -1.0
    x = sign * pos
    centre = 0.5 * (float(x.max()) + float(x.min()))
    below = centre - 0.25 * float(np.ptp(x))
    crossings: list[int] = []
    armed = bool(x[0] <= centre)  # a motion starting from the middle starts a cycle
    for i in range(1, x.shape[0]):
        if x[i] < below:
            armed = True
        elif armed and x[i - 1] < centre <= x[i]:
            crossings.append(i)
            armed = False
    return np.array(crossings, dtype=np.int64)


def excitation_frequency(recording: Recording) -> float:
    """Frequency [Hz] of the back-and-forth motion, from the crossings of the mid position."""
    up = _crossings(recording.position, upward=True)
    down = _crossings(recording.position, upward=False)
    t = recording.stamps
    if up.size >= 2:
        return 1.0 / float(np.median(np.diff(t[up])))
    both = np.sort(np.concatenate([up, down]))
    if both.size >= 2:
        return 0.5 / float(np.median(np.diff(t[both])))
    return 1.0 / float(t[-1] - t[0])


def cycle_masks(recording: Recording) -> list[BoolArray]:
    """Split a recording into motion cycles at the upward crossings of its mid position.

    A crossing counts once the position was a quarter stroke below the middle. Pieces
    shorter than half the median cycle join their neighbour; a recording with fewer than two
    crossings is one cycle.
    """
    up = _crossings(recording.position, upward=True)
    whole = [np.ones(recording.size, dtype=bool)]
    if up.size < 2:
        return whole
    period = float(np.median(np.diff(up)))
    edges = [0, *up.tolist(), recording.size]
    pieces: list[list[int]] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if hi <= lo:
            continue
        if pieces and (hi - lo < 0.5 * period or pieces[-1][1] - pieces[-1][0] < 0.5 * period):
            pieces[-1][1] = hi
        else:
            pieces.append([lo, hi])
    if len(pieces) > 1 and pieces[-1][1] - pieces[-1][0] < 0.5 * period:
        pieces[-2][1] = pieces.pop()[1]
    masks = []
    for lo, hi in pieces:
        mask = np.zeros(recording.size, dtype=bool)
        mask[lo:hi] = True
        masks.append(mask)
    return masks


@dataclass(frozen=True)
class RmseRow:
    """002 Table 5's three RMSE values [N] and the sample counts."""

    total: float
    low: float
    high: float
    samples: int


def rmse_row(velocity: FloatArray, error: FloatArray) -> RmseRow:
    """RMSE over all samples, over ``|v| <= 0.5 v_max`` and over the rest (002 Table 5)."""
    ok = np.isfinite(error)
    v, e = velocity[ok], error[ok]
    if e.size == 0:
        return RmseRow(math.nan, math.nan, math.nan, 0)
    low = np.abs(v) <= LOW_RANGE_FRACTION * float(np.max(np.abs(v)))

    def rms(values: FloatArray) -> float:
        return float(np.sqrt(np.mean(values**2))) if values.size else math.nan

    return RmseRow(rms(e), rms(e[low]), rms(e[~low]), int(e.size))
