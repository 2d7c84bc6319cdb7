"""Identification of the friction models from bags (``identify``): the fits and the report.

- `fit`: trajectory least squares over the friction core, starts, spread, correlations.
- `report`: the report's tables and plots.
"""
