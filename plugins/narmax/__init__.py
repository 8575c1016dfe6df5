"""Polynomial NARMAX identification: candidate regressors, FROLS/ERR term selection, model tables.

Library modules (``terms``, ``model``, ``regressors``, ``tsqr``, ``frols``,
``criteria``, ``pruning``, ``noise``, ``validation``) are plain numpy/polars code; ``stages.py``
adapts them as the stages ``narmax.regressors``, ``narmax.ope`` and ``narmax.validate``,
and ``plugin.py`` registers those. ``model`` is the published interface other
plugins import: the model type, its table schema, reading and writing.
"""
