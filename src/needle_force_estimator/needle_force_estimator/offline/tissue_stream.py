"""The tissue bank over a recording that arrives in pieces (no tissue state known).

:class:`ChoosingStream` has :class:`.stream.StreamingEstimator`'s interface and runs one of
them per model on the same pieces with the causal velocity: the papers' friction model and
each live candidate (the rigid tissue's and the live tissue states,
:func:`~..core.friction_config.tissue_candidates`); each wrench piece comes out with the
posterior mean of the :class:`~..core.tissue_bank.TissueBank` and its 1-sigma, as
``offline.whole_bag.estimate`` weighs its runs with the causal velocity. A friction sample
takes the weights after the last wrench sample stamped before it, so joint samples are held
until the wrench samples before them are weighed (at most the wrench stream's lag behind the
joints plus ``max_wait``).

With the zero-lag velocity one hypothesis serves the whole recording, found by
:func:`.whole_bag.search_tissue` over the whole recording's needle joint and wrench:
:class:`RecordingGather` takes them from a first pass (:func:`.process.process`), which writes
nothing; the second pass streams the model found. The search holds those four columns and one
candidate's whole-recording estimates at a time in memory (1.27 GB for an hour at 1 kHz).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from ..core.tissue_bank import TissueBank
from .stream import (
    JointPiece,
    NotStreamableError,
    StreamingEstimator,
    WrenchPiece,
    cat_pieces,
    check_wrench_stamps,
    empty_piece,
    split_piece,
)
from .whole_bag import Configs, bank_prior, choice_configs, friction_weights, weigh_friction


class ChoosingStream:
    """Streaming estimators for each model and the bank's weights (module docstring).

    Args:
        configs: The three stages' parameters (``configs.friction.chooses_tissue``).

    """

    def __init__(self, configs: Configs) -> None:
        """Create the estimators (the causal velocity) and the bank."""
        self.configs = configs
        papers, candidates = choice_configs(configs)
        self._papers = StreamingEstimator(papers)
        self._candidates = [StreamingEstimator(c) for c in candidates]
        #: the bank and its evidence so far
        self.bank = TissueBank(configs.friction, configs.cutting)
        self._joint_t = np.empty(0)  # stamps of the joint samples given, not yet released
        self._held: list[list[JointPiece]] = []  # per piece: the papers', each candidate's
        self._wrench_t = np.empty(0)  # stamps of the wrench samples given, not yet weighed
        self._decided_t = -np.inf  # stamp of the last weighed wrench sample
        # the weighed wrench samples' stamps and weights a held friction sample may need
        self._decided: tuple[np.ndarray, np.ndarray] = (
            np.empty(0), np.empty((self.bank.size, 0)))
        self._before = bank_prior(self.bank)  # the weights before the first of those
        self._released_t = -np.inf  # stamp of the last joint sample released
        self._ended = False

    @property
    def _all(self) -> list[StreamingEstimator]:
        return [self._papers, *self._candidates]

    @property
    def pending(self) -> int:
        """Wrench samples added but not yet estimated."""
        return self._papers.pending

    def add_joints(self, stamps: npt.ArrayLike, positions: npt.ArrayLike,
                   rotations: npt.ArrayLike | None = None) -> JointPiece:
        """Run every estimator over the next joint samples; the weighed ones come out."""
        self._joint_t = np.concatenate([self._joint_t, np.asarray(stamps, dtype=np.float64)])
        self._hold([e.add_joints(stamps, positions, rotations) for e in self._all])
        return self._release()

    def finish_joints(self) -> JointPiece | None:
        """The joint samples an estimator held back, once the wrench samples weigh them."""
        pieces = [e.finish_joints() for e in self._all]
        if all(p is not None for p in pieces):
            self._hold([p for p in pieces if p is not None])
        piece = self._release()
        return piece if piece.count or self._ended else None

    def add_wrenches(self, stamps: npt.ArrayLike, force_z: npt.ArrayLike) -> None:
        """Queue wrench samples for every estimator."""
        self._wrench_t = np.concatenate([self._wrench_t, np.asarray(stamps, dtype=np.float64)])
        for e in self._all:
            e.add_wrenches(stamps, force_z)

    def cutting_ready(self, *, final: bool = False) -> WrenchPiece | None:
        """The wrench samples every estimator has estimated, with the posterior mean."""
        pieces = [e.cutting_ready(final=final) for e in self._all]
        if final:
            self._ended = True
        if all(p is None for p in pieces):
            return None
        papers = pieces[0]
        if papers is None or any(p is None or p.count != papers.count for p in pieces):
            raise NotStreamableError('the friction models made different wrench pieces')
        candidates = [p.cutting for p in pieces[1:] if p is not None]
        stamps, self._wrench_t = self._wrench_t[:papers.count], self._wrench_t[papers.count:]
        weighed = self.bank.run(stamps, papers.cutting, candidates)
        if stamps.size:
            self._decided_t = float(stamps[-1])
        old_t, old_w = self._decided
        self._decided = (np.concatenate([old_t, stamps]),
                         np.concatenate([old_w, weighed.weights], axis=1))
        self._trim_decided()
        return papers._replace(cutting=self.bank.merge(papers.cutting, weighed))

    def _hold(self, pieces: list[JointPiece]) -> None:
        if any(p.count != pieces[0].count for p in pieces):
            raise NotStreamableError('the friction models made different joint pieces')
        if pieces[0].count:
            self._held.append(pieces)

    def _release(self) -> JointPiece:
        """The held joint samples stamped at or before the last weighed wrench sample."""
        if not self._held:
            return empty_piece()
        joined = [cat_pieces([held[k] for held in self._held])
                  for k in range(len(self._held[0]))]
        papers = joined[0]
        stamps = self._joint_t[:papers.count]
        count = papers.count if self._ended else int(np.searchsorted(
            stamps, self._decided_t, side='right'))
        split = [split_piece(piece, count) for piece in joined]
        rest = [r for _, r in split]
        self._held = [rest] if rest[0].count else []
        self._joint_t = self._joint_t[count:]
        papers_out = split[0][0]
        accepted = stamps[:count][papers_out.joint_valid]
        wrench_t, weights = self._decided
        at = friction_weights(wrench_t, weights, accepted, self._before)
        if count:
            self._released_t = float(stamps[count - 1])
            self._trim_decided()
        return papers_out._replace(friction=weigh_friction(
            papers_out.friction, [out.friction for out, _ in split[1:]], at,
            self.configs.friction.model_error_floor))

    def _trim_decided(self) -> None:
        """Drop the weighed wrench samples no later friction sample needs.

        (A friction sample takes the last wrench sample stamped before it, and every later one
        is stamped after the last released.)
        """
        wrench_t, weights = self._decided
        done = max(int(np.searchsorted(wrench_t, self._released_t, side='left')) - 1, 0)
        if done:
            self._before = weights[:, done - 1].copy()
        self._decided = (wrench_t[done:], weights[:, done:])


class RecordingGather:
    """The first pass of the zero-lag tissue choice: keeps the inputs, estimates nothing.

    It takes what a :class:`.stream.StreamingEstimator` is given (the needle joint's samples
    with the rotation joint's, the wrench's ``force.z``) and gives out no estimates;
    :meth:`arrays` returns them whole.
    """

    def __init__(self) -> None:
        """No samples yet."""
        self._joints: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._wrenches: list[tuple[np.ndarray, np.ndarray]] = []
        self._last_wrench = -np.inf

    def add_joints(self, stamps: npt.ArrayLike, positions: npt.ArrayLike,
                   rotations: npt.ArrayLike | None = None) -> None:
        """Keep joint samples (stamps [s], positions, rotation joint [rad]: NaN, None: none)."""
        t = np.array(stamps, dtype=np.float64)
        self._joints.append((t, np.array(positions, dtype=np.float64),
                             np.full(t.shape, np.nan) if rotations is None
                             else np.array(rotations, dtype=np.float64)))

    def finish_joints(self) -> None:
        """Nothing held back."""

    def add_wrenches(self, stamps: npt.ArrayLike, force_z: npt.ArrayLike) -> None:
        """Keep wrench samples (stamps [s], ``force.z`` [N]).

        Raises:
            NotStreamableError: A stamp is not finite or decreases (as the streamed estimator).

        """
        t = np.array(stamps, dtype=np.float64)
        if t.size:
            self._last_wrench = check_wrench_stamps(t, self._last_wrench)
            self._wrenches.append((t, np.array(force_z, dtype=np.float64)))

    def cutting_ready(self, *, final: bool = False) -> None:
        """No estimates."""

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Joint stamps, positions, wrench stamps, ``force.z``, rotations: all in order."""
        def join(parts: Sequence[tuple[np.ndarray, ...]], k: int) -> np.ndarray:
            return np.concatenate([part[k] for part in parts]) if parts else np.empty(0)
        return (join(self._joints, 0), join(self._joints, 1), join(self._wrenches, 0),
                join(self._wrenches, 1), join(self._joints, 2))
