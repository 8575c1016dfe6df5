"""Parameter estimation: coefficients of the chosen terms, and the factors they come from.

``least_squares`` fits chosen columns (with standard errors); ``tsqr`` is the tall-skinny
QR kernel; ``r_factor`` builds the R factor of ``[X Y]`` from an in-memory table,
``tsqr_scan`` from a stored table read slice by slice, ``fused`` straight from the data
(regressors and TSQR fused, so the candidate matrix never exists); ``columns`` reads
candidate columns as float64 with clear errors; ``extended_least_squares`` holds the
NARMAX noise columns, residual recursion and the ELS loop of one output (the selection it
alternates with is passed in by ``identification/noise_model.py``); ``noise_guard`` repairs a
non-invertible moving average;
``shooting`` refines coefficients on the simulation error by multiple shooting;
``instrumental`` re-estimates a selected structure with instruments (two-stage least
squares), consistent where feedback biases least squares.
"""
