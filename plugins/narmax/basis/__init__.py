"""Candidate basis: the terms a NARMAX model may be built from.

``regressors`` expands a data table into the candidate matrix (lagged variables and their
polynomial products, within episodes); ``functions`` adds user-defined candidate functions
(expressions of lagged variables) and evaluates them, for regressors and free-run simulation;
``exclusion`` keeps variables out of one output's candidates (``exclude: {odom_w: [imu_gz]}``).
"""
