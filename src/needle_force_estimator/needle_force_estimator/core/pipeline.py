"""The estimator stages as the nodes and the offline tools run them (pure Python, no rclpy).

* :class:`FrictionStage`: velocity sample -> contact length -> friction model.
* :class:`CuttingStage`: estimate buffer + cutting core + the wrench samples held while their
  estimate is not in yet (live nodes only; offline every estimate is already there).
* :class:`EstimatorPipeline`: observer -> friction -> cutting in one object, the core of
  ``needle_pipeline`` and of ``process_bag``'s per-sample path.

With no tissue state known the pipeline runs the :class:`~.tissue_bank.TissueBank`: the
papers' friction model and the suite's (the rigid tissue's, tissue states) side by side,
weighted by the likelihood of their tip forces; the posterior mean serves, with its 1-sigma.

A *token* travels with each wrench sample (the node's message header) so outputs go out stamped
with their input's stamp, in input order.

The set-up's physical facts, each declared once and read by every stage:

A parameter file (or a command line) gives the estimator's stages their values per stage
(``observer``, ``friction``, ``cutting``). A few values are facts of the set-up rather than of a
stage: the tissue surface (``entry_position``, read by the friction stage for the contact length
and by the cutting stage for the tip depth and the F/T tare), the tissue thickness and the
needle mass. :func:`share` takes the values as given (only those given, not the defaults) and:

- gives a fact declared by several stages, given to one of them, to all of them (a ``/**``
  section does the same); two stages given different values are refused (:class:`ConfigError`:
  one surface, one value);
- derives the friction's ``contact_mode`` from what was given when it was not given itself: a
  surface position means the contact is tracked from it (``'tracked'``), else ``'fixed'``;
- lists the warnings of what the values mean together: a value the chosen contact mode ignores,
  friction values that are the built-in Gellan ones (``identify`` fits the user's own).

``needle_pipeline``, ``friction_estimator``, ``cutting_estimator`` and ``process_bag`` all call
:func:`share`, so a file behaves the same live and offline (``docs/parameters.md``).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from needle_common.arrays import FloatArray
from needle_common.params import ConfigError, ParameterConfig

from .cutting import CuttingEstimator
from .cutting_config import CuttingConfig, CuttingOutput
from .estimate_buffer import EstimateBuffer, EstimateStatus
from .friction import ContactTracker, FrictionModel
from .friction_config import FrictionConfig, FrictionOutput, tissue_candidates
from .observer import VelocityObserver
from .observer_config import ObserverConfig, ObserverOutput
from .tissue_bank import FrictionBank, TissueBank, TissueEstimate

#: The estimator's stages in pipeline order: name (needle_pipeline's parameter prefix), config.
STAGES: tuple[tuple[str, type[ParameterConfig]], ...] = (('observer', ObserverConfig),
                                                          ('friction', FrictionConfig),
                                                          ('cutting', CuttingConfig))
#: The set-up's physical facts (docs/parameters.md, "The set-up"): name -> the stage(s) that
#: read it.
FACTS: dict[str, tuple[str, ...]] = {'entry_position': ('friction', 'cutting'),
                                     'tissue_thickness': ('friction',),
                                     'mass': ('cutting',)}
#: The friction values identify fits; none of them given: the built-in Gellan ones (002).
FRICTION_VALUES = ('sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c', 'alpha')
#: What a start line shows per stage (the nodes and process_bag).
KEY_PARAMETERS: dict[str, tuple[str, ...]] = {
    'friction': ('model', 'contact_mode', 'sigma0', 'sigma1', 'sigma2', 'mu_s', 'mu_c',
                 'alpha', 'entry_position', 'tissue_thickness', 'bristle_drive',
                 'tissue'),
    'cutting': ('mass', 'entry_position', 'max_wait', 'tare_samples')}


def stage_names() -> dict[str, tuple[str, ...]]:
    """Stage -> the parameter names it declares (what a parameter file may give it)."""
    return {stage: cls.parameter_names() for stage, cls in STAGES}


def shared_names() -> dict[str, tuple[str, ...]]:
    """The parameters several stages declare -> those stages (one fact, several readers)."""
    names = stage_names()
    every = {name for declared in names.values() for name in declared}
    out = {name: tuple(stage for stage, declared in names.items() if name in declared)
           for name in sorted(every)}
    return {name: stages for name, stages in out.items() if len(stages) > 1}


class Shared(NamedTuple):
    """The given values with the shared facts spread (:func:`share`).

    Attributes:
        values: Stage -> parameter name -> value: the values given, each shared fact given to
            every stage that reads it, and the derived ``contact_mode``.
        derived: Stage -> parameter names :func:`share` set (not given as such).
        notes: What was derived: (stage, line), e.g. ``('friction', 'friction.contact_mode=
            tracked: ...')``.
        warnings: What the values mean together that the user may not expect: (stage, line).

    """

    values: dict[str, dict[str, object]]
    derived: dict[str, tuple[str, ...]]
    notes: list[tuple[str, str]]
    warnings: list[tuple[str, str]]


def _text(value: object) -> str:
    """A value as a parameter file writes it: ``0.02``, ``'II'``, ``[1.0, 2.0]``."""
    if isinstance(value, float):
        return f'{value:g}'
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_text(item) for item in value) + ']'
    return repr(value) if isinstance(value, str) else str(value)


def _same(a: object, b: object) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(
            a, bool) and not isinstance(b, bool):
        return float(a) == float(b)
    return a == b


def spread(given: Mapping[str, Mapping[str, object]]
           ) -> tuple[dict[str, dict[str, object]], dict[str, list[str]]]:
    """Give each shared fact given to one stage to every stage that reads it.

    Args:
        given: Stage -> the parameters one source (a file, a command line) gives it.

    Returns:
        Stage -> the values with the facts spread; stage -> the names spread to it.

    Raises:
        ConfigError: A fact two stages are given different values of, naming both.

    """
    values = {stage: dict(given.get(stage, {})) for stage, _ in STAGES}
    derived: dict[str, list[str]] = {stage: [] for stage, _ in STAGES}
    for name, stages in shared_names().items():
        told = [(stage, values[stage][name]) for stage in stages if name in values[stage]]
        if not told:
            continue
        first_stage, first = told[0]
        for stage, value in told[1:]:
            if not _same(value, first):
                raise ConfigError(
                    f'{first_stage}.{name}={_text(first)} but {stage}.{name}={_text(value)}: '
                    f'one fact of the set-up, one value (give {name} once, e.g. in a /** '
                    'section)')
        for stage in stages:
            if name not in values[stage]:
                values[stage][name] = first
                derived[stage].append(name)
    return values, derived


def merge(sources: Sequence[Mapping[str, Mapping[str, object]]]) -> dict[str, dict[str, object]]:
    """Merge sources in order (files as repeated ``--params-file``), each spread first.

    A later source's fact replaces an earlier one's in every stage that reads it (a later file
    that moves the surface moves it for every stage).

    Raises:
        ConfigError: One source gives two values of one fact.

    """
    out: dict[str, dict[str, object]] = {stage: {} for stage, _ in STAGES}
    for source in sources:
        values, _ = spread(source)
        for stage, _cls in STAGES:
            out[stage].update(values[stage])
    return out


def share(given: Mapping[str, Mapping[str, object]]) -> Shared:
    """Spread the shared facts over the stages; derive the contact mode; list the warnings.

    Args:
        given: Stage -> the parameters given to it (not its defaults); stages missing are
            given nothing (several sources: :func:`merge` them first).

    Returns:
        The completed values, what was derived, and the warnings.

    Raises:
        ConfigError: A fact two stages are given different values of, naming both.

    """
    values, derived = spread(given)
    notes: list[tuple[str, str]] = []
    warnings: list[tuple[str, str]] = []
    friction = values['friction']
    surface = 'entry_position' in friction
    if 'contact_mode' not in friction and surface:
        friction['contact_mode'] = 'tracked'
        derived['friction'].append('contact_mode')
        notes.append(('friction', 'friction.contact_mode=tracked: the contact is tracked from '
                      'the given entry_position (contact_mode: fixed keeps contact_length)'))
    mode = friction.get('contact_mode', FrictionConfig.schema()['contact_mode'].default)
    if mode == 'fixed':
        if surface:
            warnings.append(('friction', 'friction.entry_position='
                             f'{_text(friction["entry_position"])} is not used by the '
                             'friction: contact_mode fixed takes contact_length (the cutting '
                             'stage still measures the tip depth from it); contact_mode: '
                             'tracked follows the contact from it'))
        if 'tissue_thickness' in friction:
            hint = ('' if surface else '; give entry_position (the tissue surface) to track '
                    'the contact from it, or contact_mode: detected')
            warnings.append(('friction', 'friction.tissue_thickness='
                             f'{_text(friction["tissue_thickness"])} is not used: '
                             f'contact_mode fixed takes contact_length{hint}'))
    if not any(name in friction for name in FRICTION_VALUES):
        warnings.append(('friction', 'the friction values are the built-in ones of a Gellan '
                         'phantom (002 Table 4 case 1; sigma0, mu_s, mu_c, ... not given): '
                         'for your tissue run identify on a calibration recording (ros2 run '
                         'needle_force_estimator identify --help), or take a preset '
                         '(porcine_liver.yaml, ...)'))
    return Shared(values, {stage: tuple(names) for stage, names in derived.items()}, notes,
                  warnings)


def describe(configs: Mapping[str, ParameterConfig], given: Mapping[str, Sequence[str]],
             keys: Mapping[str, Sequence[str]] | None = None) -> str:
    """``'friction.model=III-B, ..., cutting.mass=0.044058*'``: ``*`` marks given values.

    Args:
        configs: Stage -> its config.
        given: Stage -> the parameter names given (from a file, the command line or shared).
        keys: Stage -> the names to show (default :data:`KEY_PARAMETERS`).

    """
    parts = []
    for stage, names in (keys or KEY_PARAMETERS).items():
        if stage not in configs:
            continue
        values = configs[stage].to_parameters()  # type: ignore[attr-defined]
        for name in names:
            value = values[name]
            shown = f'{value:g}' if isinstance(value, float) else str(value)
            mark = '*' if name in given.get(stage, ()) else ''
            parts.append(f'{stage}.{name}={shown}{mark}')
    return ', '.join(parts)


class FrictionStage:
    """Friction estimate for each velocity sample (``friction_estimator``'s core).

    With no tissue state known (:attr:`FrictionConfig.chooses_tissue`) and ``choosing`` (the
    pipeline) it also runs the tissue bank's hypotheses beside the papers' model: the rigid
    tissue's and the live grid of tissue states (:func:`~.friction_config.tissue_candidates`),
    and :meth:`update` returns their mean under :attr:`weights` (the papers' first; the
    pipeline sets them from its :class:`~.tissue_bank.TissueBank`) with its 1-sigma. Alone,
    as ``friction_estimator``, there are no candidates.

    Args:
        config: Friction parameters (model, contact mode, velocity source).

    """

    def __init__(self, config: FrictionConfig, *, choosing: bool = False) -> None:
        """Create the model(s) and the contact tracker (``choosing``: the pipeline's bank)."""
        self._choosing = choosing
        self.contact = ContactTracker(config)
        self._configure(config)

    def _configure(self, config: FrictionConfig) -> None:
        self.config = config
        self.model = FrictionModel(config)  # from rest (z = 0)
        self._use_slow = config.source == 'slow'
        #: the bank's other hypotheses, advanced together (None: the papers' model alone)
        self.candidates = FrictionBank(tissue_candidates(config, live=True)) \
            if self._choosing and config.chooses_tissue else None
        count = 1 + (self.candidates.size if self.candidates is not None else 0)
        #: the hypotheses' weights (the papers' first), as the bank last gave them
        self.weights = np.ones(count) / count
        #: the last sample's output of the papers' model (None: refused), and the candidates'
        #: forces [N] and torques [N m] (None: refused)
        self.papers_output: FrictionOutput | None = None
        self.candidate_outputs: tuple[FloatArray, FloatArray] | None = None

    def reconfigure(self, config: FrictionConfig) -> None:
        """Apply new parameters: the model restarts from rest; a detected entry is kept."""
        entry = self.contact.entry_position
        self.contact = ContactTracker(config)
        self._configure(config)
        if entry is not None and config.contact_mode == 'detected':
            self.contact.set_entry(entry)

    def update(self, stamp: float, velocity: ObserverOutput,
               rotation: float = math.nan) -> FrictionOutput | None:
        """Friction at a velocity sample, or None if the model refused it (non-finite input).

        ``rotation``: the rotation joint's position [rad] of the same joint sample (NaN: none,
        no spin).
        """
        v_rel = velocity.velocity_slow if self._use_slow else velocity.velocity_fast
        contact = self.contact.contact_length(velocity.position)
        output = self.model.update(stamp, v_rel, contact, velocity.position, rotation)
        self.papers_output = output
        if self.candidates is None:
            return output
        self.candidate_outputs = self.candidates.update(stamp, velocity.velocity_fast, contact,
                                                        velocity.position, rotation)
        if output is None or self.candidate_outputs is None:
            return output
        forces, torques = self.candidate_outputs
        all_forces = np.concatenate(([output.force], forces))
        mean = float(self.weights @ all_forces)
        touching = bool((all_forces != 0.0).any())
        variance = float(self.weights @ (all_forces - mean) ** 2) \
            + self.config.model_error_floor ** 2 if touching else 0.0
        torque = self.weights[0] * output.friction_torque + float(self.weights[1:] @ torques)
        return output._replace(force=mean, force_std=math.sqrt(variance),
                               friction_torque=float(torque))


class CuttingResult(NamedTuple):
    """A processed (or dropped) wrench sample."""

    token: Any
    stamp: float
    output: CuttingOutput | None
    status: EstimateStatus


class CuttingStage:
    """Cutting force for each wrench sample, waiting a bounded time for its estimate.

    Args:
        config: Cutting parameters (``max_wait``, ``max_estimate_age``, mass, ...).
        on_entry: Called once with the insertion position of the first detected puncture
            (the friction stage's ``'detected'`` contact mode takes its entry from it).
        bank: A bank of one hypothesis that gives each output its 1-sigma (the
            ``cutting_estimator`` node's; None: the owner weighs the outputs, as
            :class:`EstimatorPipeline` does).

    """

    def __init__(self, config: CuttingConfig,
                 on_entry: Callable[[float], None] | None = None, *,
                 bank: TissueBank | None = None) -> None:
        """Create the buffer and the estimator."""
        self.config = config
        self.bank = bank
        self.buffer = EstimateBuffer.from_config(config)
        self.estimator = CuttingEstimator(config)
        self._pending: deque[tuple[float, float, Any]] = deque()
        self._on_entry = on_entry
        self._entry_reported = False

    def reconfigure(self, config: CuttingConfig) -> None:
        """Apply new parameters (the bias, the cut track and the puncture history are kept)."""
        self.config = config
        self.estimator.reconfigure(config)

    @property
    def pending(self) -> int:
        """Wrench samples held, waiting for their estimate."""
        return len(self._pending)

    def add_wrench(self, stamp: float, force_z: float, token: Any) -> None:
        """Queue a wrench sample; :meth:`process` emits it when its estimate is in."""
        self._pending.append((stamp, force_z, token))

    def process(self, now: float | None) -> list[CuttingResult]:
        """Emit every queued sample whose estimate is ready (or whose wait ran out).

        Args:
            now: Current time [s] on the stamps' clock; None = offline, never wait.

        Returns:
            Results in input order; ``output`` None marks a dropped sample (non-finite force,
            missing estimate, or a stamp not after the previous one) for the caller to count.

        """
        results: list[CuttingResult] = []
        while self._pending:
            stamp, force_z, token = self._pending[0]
            estimate = self.buffer.interpolate(stamp, now=now)
            if estimate.status is EstimateStatus.WAIT:
                break
            self._pending.popleft()
            output = None
            if estimate.status is not EstimateStatus.MISSING:
                output = self.estimator.update_estimate(stamp, force_z, estimate)
                if output is not None and self.bank is not None:
                    output = self.bank.update(stamp, output, output.estimate_stale, ())
            results.append(CuttingResult(token, stamp, output, estimate.status))
            if (not self._entry_reported and self._on_entry is not None
                    and self.estimator.entry_detected_position is not None):
                self._entry_reported = True
                self._on_entry(self.estimator.entry_detected_position)
        return results


#: The live tissue estimate goes out at most once per this period of the wrench stamps [s].
TISSUE_ESTIMATE_PERIOD = 0.1


class EstimatorPipeline:
    """Observer -> friction -> cutting in one object (``needle_pipeline``, ``process_bag``).

    Each cutting output goes through the :class:`TissueBank`. With no tissue state known the
    papers' friction goes into the cutting stage's buffer, the candidates' into a second one
    alike (one interpolation gives them all at a wrench stamp), and each cutting output comes
    out with the posterior mean's friction and its 1-sigma (the friction stage takes the
    weights from the next sample on); with a known tissue the bank has one hypothesis and
    gives the 1-sigma only.

    Args:
        observer: Observer parameters.
        friction: Friction parameters.
        cutting: Cutting parameters.

    """

    def __init__(self, observer: ObserverConfig, friction: FrictionConfig,
                 cutting: CuttingConfig) -> None:
        """Create the three stages."""
        self.observer = VelocityObserver(observer)
        self.friction = FrictionStage(friction, choosing=True)
        self.cutting = CuttingStage(cutting, on_entry=self._entry_detected)
        self._bank_for(friction)

    def _bank_for(self, friction: FrictionConfig) -> None:
        #: the tissue bank (one hypothesis when the tissue is known)
        self.bank = TissueBank(friction, self.cutting.config)
        #: the candidates' frictions beside the velocity estimates (the rigid tissue's in
        #: the friction column, every candidate's in the extra ones)
        self._candidate_buffer = EstimateBuffer.from_config(
            self.cutting.config, extra=len(self.bank.candidates)) \
            if self.bank.candidates else None
        self.friction.weights = self.bank.weights
        self._estimate_stamp = -math.inf

    def tissue_estimate(self, stamp: float) -> TissueEstimate | None:
        """The bank's tissue estimate, when it weighs tissue hypotheses and one is due.

        Due once :data:`TISSUE_ESTIMATE_PERIOD` of wrench stamps has passed since the last
        (``stamp``: the newest wrench stamp processed).
        """
        if not self.bank.candidates or stamp < self._estimate_stamp + TISSUE_ESTIMATE_PERIOD:
            return None
        self._estimate_stamp = stamp
        return self.bank.estimate()

    def reconfigure_friction(self, config: FrictionConfig) -> None:
        """New friction parameters: the model(s) and the tissue bank start again."""
        self.friction.reconfigure(config)
        self._bank_for(config)

    def reconfigure_cutting(self, config: CuttingConfig) -> None:
        """New cutting parameters, the state kept as :meth:`CuttingStage.reconfigure` keeps it.

        The tissue bank keeps its evidence and takes the new ``track_tolerance``.
        """
        self.cutting.reconfigure(config)
        self.bank.cutting = config

    def _entry_detected(self, position: float) -> None:
        if self.friction.config.contact_mode == 'detected':
            self.friction.contact.set_entry(position)

    def on_joint(self, stamp: float, position_joint: float, rotation: float = math.nan
                 ) -> tuple[ObserverOutput | None, FrictionOutput | None]:
        """Process a joint sample; returns the velocity and friction estimates (None = dropped).

        ``rotation``: the rotation joint's position [rad] in the same sample (NaN: none).
        """
        velocity = self.observer.update(stamp, position_joint)
        if velocity is None:
            return None, None
        friction = self.friction.update(stamp, velocity, rotation)
        if friction is not None:
            papers = friction.force
            outputs = self.friction.candidate_outputs
            if self._candidate_buffer is not None and self.friction.papers_output is not None \
                    and outputs is not None:
                papers = self.friction.papers_output.force  # the cutting buffer: the papers'
                forces = outputs[0]
                self._candidate_buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                            velocity.velocity_slow, velocity.acceleration,
                                            float(forces[0]), friction.contact_length,
                                            extra=forces)
            self.cutting.buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                     velocity.velocity_slow, velocity.acceleration,
                                     papers, friction.contact_length)
        return velocity, friction

    def on_wrench(self, stamp: float, force_z: float, token: Any,
                  now: float | None) -> list[CuttingResult]:
        """Queue a wrench sample and return every sample now ready."""
        if not (math.isfinite(stamp) and math.isfinite(force_z)):
            return [CuttingResult(token, stamp, None, EstimateStatus.MISSING)]
        self.cutting.add_wrench(stamp, force_z, token)
        return self.process(now)

    def process(self, now: float | None) -> list[CuttingResult]:
        """Every queued wrench sample now ready (:meth:`CuttingStage.process`), weighed."""
        results = self.cutting.process(now)
        weighed = []
        for result in results:
            if result.output is not None:
                frictions = self._candidate_buffer.interpolate_extra(result.stamp, now=now)[1] \
                    if self._candidate_buffer is not None else ()
                result = result._replace(output=self.bank.update(
                    result.stamp, result.output, result.output.estimate_stale, frictions))
            weighed.append(result)
        self.friction.weights = self.bank.weights
        return weighed
