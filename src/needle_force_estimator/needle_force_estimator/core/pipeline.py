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
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from .cutting import CuttingEstimator
from .cutting_config import CuttingConfig, CuttingOutput
from .estimate_buffer import EstimateBuffer, EstimateStatus
from .friction import ContactTracker, FrictionModel
from .friction_config import FrictionConfig, FrictionOutput, tissue_candidates
from .observer import VelocityObserver
from .observer_config import ObserverConfig, ObserverOutput
from .tissue_bank import TissueBank, TissueEstimate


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
        self.candidates = [FrictionModel(c) for c in tissue_candidates(config, live=True)] \
            if self._choosing and config.chooses_tissue else []
        #: the hypotheses' weights (the papers' first), as the bank last gave them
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
        if not self.candidates:
            return output
        self.candidate_outputs = [model.update(stamp, velocity.velocity_fast, contact,
                                               velocity.position, rotation)
                                  for model in self.candidates]
        forces = [o.force for o in self.candidate_outputs if o is not None]
        if output is None or len(forces) < len(self.candidates):
            return output
        all_forces = np.array([output.force, *forces])
        mean = float(self.weights @ all_forces)
        touching = bool((all_forces != 0.0).any())
        variance = float(self.weights @ (all_forces - mean) ** 2) \
            + self.config.model_error_floor ** 2 if touching else 0.0
        torques = [output.friction_torque,
                   *(o.friction_torque for o in self.candidate_outputs if o is not None)]
        return output._replace(force=mean, force_std=math.sqrt(variance),
                               friction_torque=float(self.weights @ np.array(torques)))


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
