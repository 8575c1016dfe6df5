"""Polynomial NARMAX identification: candidate regressors, FROLS/ERR term selection, model tables.

Library modules (``terms``, ``model``, ``regressors``, ``tsqr``, ``frols``,
``criteria``, ``pruning``) are plain numpy/polars code; ``plugin.py`` wraps them
as the stages ``narmax.regressors`` and ``narmax.ope``.
"""
