"""The tissue choice over a recording that arrives in pieces (no tissue state known).

:class:`ChoosingStream` has :class:`.stream.StreamingEstimator`'s interface and runs two of
them on the same pieces, one with the papers' friction model and one with the rigid tissue's
(:meth:`FrictionConfig.still_tissue`); each wrench piece comes out with the model the
:class:`~..core.pipeline.TissueChoice` chose per sample (causal), as `offline.estimate` merges
its two runs with the causal velocity. With the zero-lag velocity a first pass through it
gathers the evidence (:attr:`ChoosingStream.choice`) and a second one streams the model it
chooses for the whole recording (:func:`.process.process`). A friction sample follows the
choice after the last wrench sample stamped before it, so joint samples are held until the
wrench samples before them are decided (at most the wrench stream's lag behind the joints plus
``max_wait``).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..core.pipeline import TissueChoice, friction_choice, merge_choice, merge_friction
from .stream import (
    JointPiece,
    NotStreamableError,
    StreamingEstimator,
    WrenchPiece,
    cat_pieces,
    empty_piece,
    split_piece,
)
from .whole_bag import Configs, choice_configs


class ChoosingStream:
    """Two streaming estimators and the choice between them (see the module docstring).

    Args:
        configs: The three stages' parameters (``configs.friction.chooses_tissue``).
        zero_lag: The zero-lag velocity instead of the live observers'.

    """

    def __init__(self, configs: Configs, *, zero_lag: bool = False) -> None:
        """Create both estimators and the choice."""
        self.configs = configs
        papers, still = choice_configs(configs)
        self._papers = StreamingEstimator(papers, zero_lag=zero_lag)
        self._still = StreamingEstimator(still, zero_lag=zero_lag)
        #: the choice and its evidence so far
        self.choice = TissueChoice(configs.friction, configs.cutting)
        self._joint_t = np.empty(0)  # stamps of the joint samples given, not yet released
        self._held: list[tuple[JointPiece, JointPiece]] = []
        self._wrench_t = np.empty(0)  # stamps of the wrench samples given, not yet decided
        self._decided_t = -np.inf  # stamp of the last decided wrench sample
        self._decided: tuple[np.ndarray, np.ndarray] = (np.empty(0), np.empty(0, dtype=bool))
        self._ended = False
        self._counts = (0, 0)  # wrench samples with the rigid tissue's model, all

    @property
    def share(self) -> float:
        """The share of the wrench samples so far that had the rigid tissue's model."""
        return self._counts[0] / self._counts[1] if self._counts[1] else 0.0

    @property
    def pending(self) -> int:
        """Wrench samples added but not yet estimated."""
        return self._papers.pending

    def add_joints(self, stamps: npt.ArrayLike, positions: npt.ArrayLike) -> JointPiece:
        """Run both estimators over the next joint samples; the decided ones come out."""
        self._joint_t = np.concatenate([self._joint_t, np.asarray(stamps, dtype=np.float64)])
        self._hold(self._papers.add_joints(stamps, positions),
                   self._still.add_joints(stamps, positions))
        return self._release()

    def finish_joints(self) -> JointPiece | None:
        """The joint samples either estimator held back, once the wrench samples decide them."""
        papers, still = self._papers.finish_joints(), self._still.finish_joints()
        if papers is not None and still is not None:
            self._hold(papers, still)
        piece = self._release()
        return piece if piece.count or self._ended else None

    def add_wrenches(self, stamps: npt.ArrayLike, force_z: npt.ArrayLike) -> None:
        """Queue wrench samples for both estimators."""
        self._wrench_t = np.concatenate([self._wrench_t, np.asarray(stamps, dtype=np.float64)])
        self._papers.add_wrenches(stamps, force_z)
        self._still.add_wrenches(stamps, force_z)

    def cutting_ready(self, *, final: bool = False) -> WrenchPiece | None:
        """The wrench samples both estimators have estimated, with the chosen model's values."""
        papers = self._papers.cutting_ready(final=final)
        still = self._still.cutting_ready(final=final)
        if final:
            self._ended = True
        if papers is None and still is None:
            return None
        if papers is None or still is None or papers.count != still.count:
            raise NotStreamableError('the two friction models made different wrench pieces')
        chosen = self.choice.choose(papers.cutting, still.cutting)
        self._counts = (self._counts[0] + int(chosen.sum()), self._counts[1] + chosen.size)
        stamps, self._wrench_t = self._wrench_t[:papers.count], self._wrench_t[papers.count:]
        if stamps.size:
            self._decided_t = float(stamps[-1])
        # the decided wrench samples a held friction sample may still need (the last before it)
        keep = max(stamps.size, 1)
        self._decided = (np.concatenate([self._decided[0], stamps])[-keep - 1:],
                         np.concatenate([self._decided[1], chosen])[-keep - 1:])
        return papers._replace(cutting=merge_choice(papers.cutting, still.cutting, chosen))

    def _hold(self, papers: JointPiece, still: JointPiece) -> None:
        if papers.count != still.count:
            raise NotStreamableError('the two friction models made different joint pieces')
        if papers.count:
            self._held.append((papers, still))

    def _release(self) -> JointPiece:
        """The held joint samples stamped at or before the last decided wrench sample."""
        papers = cat_pieces([p for p, _ in self._held]) if self._held else None
        if papers is None:
            return empty_piece()
        still = cat_pieces([s for _, s in self._held])
        stamps = self._joint_t[:papers.count]
        count = papers.count if self._ended else int(np.searchsorted(
            stamps, self._decided_t, side='right'))
        (papers_out, papers_rest), (still_out, still_rest) = (split_piece(papers, count),
                                                              split_piece(still, count))
        self._held = [(papers_rest, still_rest)] if papers_rest.count else []
        self._joint_t = self._joint_t[count:]
        accepted = stamps[:count][papers_out.joint_valid]
        wrench_t, chosen = self._decided
        at = friction_choice(wrench_t, chosen, accepted, before=False)
        return papers_out._replace(friction=merge_friction(papers_out.friction,
                                                           still_out.friction, at))
