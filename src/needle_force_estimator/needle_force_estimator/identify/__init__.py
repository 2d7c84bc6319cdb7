"""Identification of the friction models from bags (``identify``): the fits and the report.

- `recording`: one bag's data made ready (velocities, contact, measured friction), the masks of
  the scored samples, the strokes.
- `fit`: trajectory least squares over the friction core, starts, spread, correlations.
- `report`: the report's tables and plots; `report_text`: FITTED's header and report.md's text.
- `workflow`: what ``identify`` runs: an `IdentifyRequest` in, an `IdentifyResult` out.

The package re-exports the public API of `recording` and `fit`
(``from needle_force_estimator import identify``).
"""

from .fit import (
    DYNAMIC_MODELS,
    FIT_MODELS,
    LAMBDA_SET,
    MODEL_PARAMETERS,
    TISSUE_PARAMETERS,
    Fit,
    choose_slow_gain,
    data_start,
    fit_karnopp_model,
    fit_model,
    fits_tissue,
    fitted_names,
    model_config,
    simulate,
)
from .recording import (
    IdentificationError,
    Recording,
    RmseRow,
    check_identification,
    cutting_mask,
    cycle_masks,
    excitation_frequency,
    make_recording,
    rmse_row,
    tip_free_mask,
    tracked_geometry,
    with_slow_gain,
    zero_lag_velocity,
)

__all__ = [
    'DYNAMIC_MODELS',
    'FIT_MODELS',
    'Fit',
    'IdentificationError',
    'LAMBDA_SET',
    'MODEL_PARAMETERS',
    'Recording',
    'RmseRow',
    'TISSUE_PARAMETERS',
    'check_identification',
    'choose_slow_gain',
    'cutting_mask',
    'cycle_masks',
    'data_start',
    'excitation_frequency',
    'fit_karnopp_model',
    'fit_model',
    'fits_tissue',
    'fitted_names',
    'make_recording',
    'model_config',
    'rmse_row',
    'simulate',
    'tip_free_mask',
    'tracked_geometry',
    'with_slow_gain',
    'zero_lag_velocity',
]
