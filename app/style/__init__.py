"""Pure style core: features, regressors, evaluation, inversion, transfer, Effort estimates.

Imports numpy, numba, scikit-learn and ``app.motion`` only.
"""
