"""The suite's models the tissue choice tries when no tissue state is known (pure Python).

The rigid tissue's (``tissue_damping`` 0) first, then Kelvin-Voigt tissue states on a grid of
stiffness k_t, time constant c_t / k_t and engagement (``tissue_search: grid``):

* offline with the zero-lag velocity (``process_bag``'s default) the whole grid, searched for
  the one model that fits the recording (:func:`~..offline.whole_bag.search_tissue`);
* live and ``--causal`` every other stiffness and time constant of it, run side by side with
  the papers' model and chosen per sample (:class:`~.pipeline.TissueChoice`).

``tissue_search: rigid`` tries the rigid tissue's alone, in both.
"""

from __future__ import annotations

from dataclasses import replace

from .friction_config import TISSUE_ENGAGEMENTS, FrictionConfig

#: The tissue states beside the rigid tissue: stiffness k_t [N/m] x time constant c_t / k_t
#: [s] x engagement, a grid wide enough for the reference tissues (Gellan 300 N/m and 3.3 s,
#: liver 300 N/m and 0.2 s, porcine tissue 400 N/m and 0.75 s, a firm one 8 kN/m and 0.04 s).
SEARCH_STIFFNESSES = (100.0, 300.0, 1000.0, 3000.0, 10000.0, 30000.0)
SEARCH_TIME_CONSTANTS = (0.03, 0.1, 0.3, 1.0, 3.0)
#: Live (every sample, all candidates side by side) every other point of each axis: a decade
#: apart, 300-30000 N/m and 0.1-1 s (12 states with both engagements)
LIVE_STIFFNESSES = SEARCH_STIFFNESSES[1::2]
LIVE_TIME_CONSTANTS = SEARCH_TIME_CONSTANTS[1::2]
#: The rigid tissue's model is kept unless a tissue state's sum of squares is below this share
#: of its own (the simpler model, two parameters fewer, where the evidence does not tell them
#: apart: on a slab that does not move the stiffest states fit it as well)
SEARCH_PARSIMONY = 0.9


def tissue_candidates(friction_config: FrictionConfig, *, live: bool = False
                      ) -> list[FrictionConfig]:
    """The suite's models the tissue choice tries: the rigid tissue's first.

    Args:
        friction_config: The friction parameters (no tissue state known).
        live: The live grid (:data:`LIVE_STIFFNESSES` x :data:`LIVE_TIME_CONSTANTS`), not the
            offline search's.

    """
    rigid = friction_config.still_tissue()
    if friction_config.tissue_search == 'rigid':
        return [rigid]
    stiffnesses, time_constants = ((LIVE_STIFFNESSES, LIVE_TIME_CONSTANTS) if live
                                   else (SEARCH_STIFFNESSES, SEARCH_TIME_CONSTANTS))
    return [rigid] + [replace(rigid, tissue_stiffness=k, tissue_damping=k * tau,
                              tissue_engagement=engagement)
                      for k in stiffnesses for tau in time_constants
                      for engagement in TISSUE_ENGAGEMENTS]


def tissue_name(friction_config: FrictionConfig) -> str:
    """A candidate of the tissue choice in words, with the parameters that declare it."""
    if friction_config.tissue_stiffness <= 0.0:
        return "the rigid tissue's model (tissue_damping: 0.0)"
    return (f'the tissue state tissue_stiffness: {friction_config.tissue_stiffness:g}, '
            f'tissue_damping: {friction_config.tissue_damping:g}, tissue_engagement: '
            f'{friction_config.tissue_engagement}')
