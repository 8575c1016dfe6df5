"""narmax-pipe's engine: YAML pipelines, pluggy stage plugins, a content-addressed Parquet cache.

A plugin needs nothing from the engine but what this module exports::

    from pipeline import hookimpl, StageSpec, Params, Table
"""

import pluggy

from pipeline.errors import ConfigError, DataError, PipeError, StageError, data_errors
from pipeline.parts import Partitioned, Parts
from pipeline.stage import Input, NoParams, Params, SimpleContext, StageContext, StageSpec
from pipeline.table import Table

hookimpl = pluggy.HookimplMarker("narmax_pipe")

__all__ = [
    "ConfigError",
    "DataError",
    "Input",
    "NoParams",
    "Params",
    "Partitioned",
    "Parts",
    "PipeError",
    "SimpleContext",
    "StageContext",
    "StageError",
    "StageSpec",
    "Table",
    "data_errors",
    "hookimpl",
]
