"""A custom stage: a moving average of one column, within each episode."""

import polars as pl
from pydantic import Field

from pipeline import Params, StageSpec, hookimpl


class SmoothParams(Params):
    column: str = Field(description="Column to smooth.")
    window: int = Field(3, ge=1, description="Window length in rows.")


def smooth(inputs, params: SmoothParams, ctx):
    df = inputs["data"].df
    mean = pl.col(params.column).rolling_mean(params.window, min_samples=1).over("episode")
    return df.with_columns(mean.alias(f"{params.column}_smooth"))


@hookimpl
def pipe_register_stages(register):
    register(StageSpec("my.smooth", smooth, SmoothParams, inputs=("data",), doc="Moving average of a column."))
