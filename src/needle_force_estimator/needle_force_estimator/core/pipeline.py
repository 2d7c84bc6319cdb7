"""The estimator stages as the nodes and the offline tools run them (pure Python, no rclpy).

* :class:`FrictionStage`: velocity sample -> contact length -> friction model.
* :class:`CuttingStage`: estimate buffer + cutting core + the wrench samples held while their
  estimate is not in yet (live nodes only; offline every estimate is already there).
* :class:`EstimatorPipeline`: observer -> friction -> cutting in one object, the core of
  ``needle_pipeline`` and of ``process_bag``'s per-sample path.

With no tissue state known the pipeline runs the :class:`~.tissue_choice.TissueChoice`: the
papers' friction model or one of the suite's (the rigid tissue's, tissue states), chosen by
their tip forces where the tip is free or its force bounded.

A *token* travels with each wrench sample (the node's message header) so outputs go out stamped
with their input's stamp, in input order.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from needle_common.params import ParameterConfig

from .cutting import CuttingEstimator
from .cutting_config import CuttingConfig, CuttingOutput
from .estimate_buffer import EstimateBuffer, EstimateStatus
from .friction import ContactTracker, FrictionModel
from .friction_config import FrictionConfig, FrictionOutput, tissue_candidates
from .observer import VelocityObserver
from .observer_config import ObserverConfig, ObserverOutput
from .tissue_choice import AVERAGE, TissueChoice, mean_friction

#: The estimator's stages in pipeline order: name (needle_pipeline's parameter prefix), config.
STAGES: tuple[tuple[str, type[ParameterConfig]], ...] = (('observer', ObserverConfig),
                                        ('friction', FrictionConfig), ('cutting', CuttingConfig))


def stage_names() -> dict[str, tuple[str, ...]]:
    """Stage -> the parameter names it declares (what a parameter file may give it)."""
    return {stage: cls.parameter_names() for stage, cls in STAGES}


class FrictionStage:
    """Friction estimate for each velocity sample (``friction_estimator``'s core).

    With no tissue state known (:attr:`FrictionConfig.chooses_tissue`) and ``choosing`` (the
    pipeline) it also runs the tissue choice's candidates beside the papers' model (the
    default's fallback): the rigid tissue's and the live grid of tissue states
    (:func:`~.friction_config.tissue_candidates`); :attr:`chosen` says which one
    :meth:`update` returns (-1: the papers'; :data:`~.tissue_choice.AVERAGE`: the mean with
    :attr:`weights`; the pipeline sets both from its :class:`~.tissue_choice.TissueChoice`;
    alone, as ``friction_estimator``, there are no candidates).

    Args:
        config: Friction parameters (model, contact mode, velocity source).

    """

    def __init__(self, config: FrictionConfig, *, choosing: bool = False) -> None:
        """Create the model(s) and the contact tracker (``choosing``: the pipeline's choice)."""
        self._choosing = choosing
        self.contact = ContactTracker(config)
        self._configure(config)

    def _configure(self, config: FrictionConfig) -> None:
        self.config = config
        self.model = FrictionModel(config)  # from rest (z = 0)
        self._use_slow = config.source == 'slow'
        self.candidates = [FrictionModel(c) for c in tissue_candidates(config, live=True)] \
            if self._choosing and config.chooses_tissue else []
        self.chosen = -1
        #: the models' weights while :attr:`chosen` is the mean (the papers' first)
        self.weights = np.ones(len(self.candidates) + 1) / (len(self.candidates) + 1)
        #: the last sample's outputs of the papers' model and of each candidate (None:
        #: refused)
        self.papers_output: FrictionOutput | None = None
        self.candidate_outputs: list[FrictionOutput | None] = []

    def reconfigure(self, config: FrictionConfig) -> None:
        """Apply new parameters: the model restarts from rest; a detected entry is kept."""
        entry = self.contact.entry_position
        self.contact = ContactTracker(config)
        self._configure(config)
        if entry is not None and config.contact_mode == 'detected':
            self.contact.set_entry(entry)

    def update(self, stamp: float, velocity: ObserverOutput) -> FrictionOutput | None:
        """Friction at a velocity sample, or None if the model refused it (non-finite input)."""
        v_rel = velocity.velocity_slow if self._use_slow else velocity.velocity_fast
        contact = self.contact.contact_length(velocity.position)
        output = self.model.update(stamp, v_rel, contact, velocity.position)
        self.papers_output = output
        if not self.candidates:
            return output
        self.candidate_outputs = [model.update(stamp, velocity.velocity_fast, contact,
                                               velocity.position)
                                  for model in self.candidates]
        outputs = self.candidate_outputs
        if self.chosen == AVERAGE:
            forces = [o.force for o in outputs if o is not None]
            if output is None or len(forces) < len(outputs):
                return output
            return output._replace(force=float(mean_friction(
                self.weights[:, None], output.force, forces)[0]))
        chosen = outputs[self.chosen] if self.chosen >= 0 else None
        return chosen if chosen is not None and output is not None else output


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

    """

    def __init__(self, config: CuttingConfig,
                 on_entry: Callable[[float], None] | None = None) -> None:
        """Create the buffer and the estimator."""
        self.config = config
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
            results.append(CuttingResult(token, stamp, output, estimate.status))
            if (not self._entry_reported and self._on_entry is not None
                    and self.estimator.entry_detected_position is not None):
                self._entry_reported = True
                self._on_entry(self.estimator.entry_detected_position)
        return results


class EstimatorPipeline:
    """Observer -> friction -> cutting in one object (``needle_pipeline``, ``process_bag``).

    With no tissue state known it also makes the :class:`TissueChoice`: the papers' friction
    goes into the cutting stage's buffer, the candidates' into a second one alike (one
    interpolation gives them all at a wrench stamp), and each
    cutting output comes out with the chosen model's friction (the friction stage follows the
    choice from the next sample on).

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
        self._choice_for(friction)

    def _choice_for(self, friction: FrictionConfig) -> None:
        self.choice = TissueChoice(friction, self.cutting.config) if friction.chooses_tissue \
            else None
        #: the candidates' frictions beside the velocity estimates (the rigid tissue's in
        #: the friction column, every candidate's in the extra ones)
        self._candidate_buffer = EstimateBuffer.from_config(
            self.cutting.config, extra=len(self.choice.candidates)) \
            if self.choice is not None else None
        self.friction.chosen = self.choice.chosen if self.choice is not None else -1
        if self.choice is not None:
            self.friction.weights = self.choice.weights

    def reconfigure_friction(self, config: FrictionConfig) -> None:
        """New friction parameters: the model(s) and the tissue choice start again."""
        self.friction.reconfigure(config)
        self._choice_for(config)

    def reconfigure_cutting(self, config: CuttingConfig) -> None:
        """New cutting parameters, the state kept as :meth:`CuttingStage.reconfigure` keeps it.

        The tissue choice keeps its evidence and takes the new ``track_tolerance``.
        """
        self.cutting.reconfigure(config)
        if self.choice is not None:
            self.choice.cutting = config

    def _entry_detected(self, position: float) -> None:
        if self.friction.config.contact_mode == 'detected':
            self.friction.contact.set_entry(position)

    def on_joint(self, stamp: float, position_joint: float
                 ) -> tuple[ObserverOutput | None, FrictionOutput | None]:
        """Process a joint sample; returns the velocity and friction estimates (None = dropped)."""
        velocity = self.observer.update(stamp, position_joint)
        if velocity is None:
            return None, None
        friction = self.friction.update(stamp, velocity)
        if friction is not None:
            papers = friction.force
            outputs = self.friction.candidate_outputs
            if self._candidate_buffer is not None and self.friction.papers_output is not None \
                    and outputs and all(o is not None for o in outputs):
                papers = self.friction.papers_output.force  # the cutting buffer: the papers'
                forces = [o.force for o in outputs if o is not None]
                self._candidate_buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                            velocity.velocity_slow, velocity.acceleration,
                                            forces[0], friction.contact_length, extra=forces)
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
        """Every queued wrench sample now ready (:meth:`CuttingStage.process`), chosen."""
        results = self.cutting.process(now)
        if self.choice is None or self._candidate_buffer is None:
            return results
        chosen = []
        for result in results:
            if result.output is not None:
                frictions = self._candidate_buffer.interpolate_extra(result.stamp, now=now)[1]
                result = result._replace(output=self.choice.update(
                    result.output, result.output.estimate_stale, frictions))
            chosen.append(result)
        self.friction.chosen, self.friction.weights = self.choice.chosen, self.choice.weights
        return chosen
