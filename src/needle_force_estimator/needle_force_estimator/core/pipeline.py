"""The estimator stages as the nodes and the offline tools run them (pure Python, no rclpy).

* :class:`FrictionStage`: velocity sample -> contact length -> friction model.
* :class:`CuttingStage`: estimate buffer + cutting core + the wrench samples held while their
  estimate is not in yet (live nodes only; offline every estimate is already there).
* :class:`EstimatorPipeline`: observer -> friction -> cutting in one object, the core of
  ``needle_pipeline`` and of ``process_bag``'s per-sample path.

A *token* travels with each wrench sample (the node's message header) so outputs go out stamped
with their input's stamp, in input order.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any, NamedTuple

from .contact import ContactTracker
from .cutting import CuttingEstimator
from .cutting_config import CuttingConfig, CuttingOutput
from .estimate_buffer import EstimateBuffer, EstimateStatus
from .friction import FrictionModel
from .friction_config import FrictionConfig, FrictionOutput
from .observer import VelocityObserver
from .observer_config import ObserverConfig, ObserverOutput


class FrictionStage:
    """Friction estimate for each velocity sample (``friction_estimator``'s core).

    Args:
        config: Friction parameters (model, contact mode, velocity source).

    """

    def __init__(self, config: FrictionConfig) -> None:
        """Create the model and the contact tracker."""
        self.config = config
        self.model = FrictionModel(config)
        self.contact = ContactTracker(config)
        self._use_slow = config.source == 'slow'

    def reconfigure(self, config: FrictionConfig) -> None:
        """Apply new parameters: the model restarts from rest; a detected entry is kept."""
        entry = self.contact.entry_position
        self.config = config
        self.model = FrictionModel(config)  # restarts from rest (z = 0) with the new model
        self.contact = ContactTracker(config)
        self._use_slow = config.source == 'slow'
        if entry is not None and config.contact_mode == 'detected':
            self.contact.set_entry(entry)

    def update(self, stamp: float, velocity: ObserverOutput) -> FrictionOutput | None:
        """Friction at a velocity sample, or None if the model refused it (non-finite input)."""
        v_rel = velocity.velocity_slow if self._use_slow else velocity.velocity_fast
        return self.model.update(stamp, v_rel, self.contact.contact_length(velocity.position),
                                 velocity.position)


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

    Args:
        observer: Observer parameters.
        friction: Friction parameters.
        cutting: Cutting parameters.

    """

    def __init__(self, observer: ObserverConfig, friction: FrictionConfig,
                 cutting: CuttingConfig) -> None:
        """Create the three stages."""
        self.observer = VelocityObserver(observer)
        self.friction = FrictionStage(friction)
        self.cutting = CuttingStage(cutting, on_entry=self._entry_detected)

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
            self.cutting.buffer.push(stamp, velocity.position, velocity.velocity_fast,
                                     velocity.velocity_slow, velocity.acceleration,
                                     friction.force, friction.contact_length)
        return velocity, friction

    def on_wrench(self, stamp: float, force_z: float, token: Any,
                  now: float | None) -> list[CuttingResult]:
        """Queue a wrench sample and return every sample now ready."""
        if not (math.isfinite(stamp) and math.isfinite(force_z)):
            return [CuttingResult(token, stamp, None, EstimateStatus.MISSING)]
        self.cutting.add_wrench(stamp, force_z, token)
        return self.cutting.process(now)
