"""The ``narmax.validate`` stage: one-step and free-run validation of identified models.

A thin wrapper of :mod:`plugins.narmax.validation`; see there for the method.
"""

from __future__ import annotations

from typing import Any, Literal

import polars as pl
from pydantic import Field, model_validator

from pipeline import DataError, Input, Params, StageContext, StageSpec, Table, hookimpl
from plugins.narmax.model import Model, models_from_table
from plugins.narmax.validation import MODES, select_validation, validate
from plugins.narmax.validation_plot import plot_validation

_POSITION = "__narmax_validate_k__"


class EpisodeSplit(Params):
    """A validation split by fraction: ``{fraction: 0.5, part: last, by: rows}``."""

    fraction: float = Field(0.5, gt=0.0, le=1.0, description="Share of the data used for validation.")
    part: Literal["first", "last"] = Field("last", description="Validate on the first or the last part.")
    by: Literal["episodes", "rows"] = Field(
        "episodes",
        description=(
            "'episodes': that share of whole episodes, in order of first appearance (separate runs); "
            "'rows': that share of every episode's rows (the second half of one long recording)."
        ),
    )


class ValidateParams(Params):
    """Parameters of ``narmax.validate``."""

    mode: Literal["one_step", "free_run", "both"] = Field(
        "both",
        description=(
            "one_step: every regressor from the data; free_run: the models fed their own past outputs, "
            "reset from real data at the start of each episode; both."
        ),
    )
    episodes: list[int | str] | EpisodeSplit | None = Field(
        None,
        description=(
            "The validation split: null for every row, a list of episode ids, or "
            "{fraction: 0.5, part: last, by: episodes|rows}."
        ),
    )
    episode: str | None = Field(
        "episode", description="The episode column; null when the data is one recording."
    )
    reference: dict[str, str] | None = Field(
        None,
        description=(
            "Output -> another column to compare the predictions with too, e.g. {omega: omega_hw} "
            "for the Spearman correlation with the hard-wired controller (paper, section 3.4.1)."
        ),
    )
    correlation_tests: bool = Field(
        True, description="Run Billings' correlation tests on the one-step residuals."
    )
    max_lag: int = Field(20, ge=1, description="Largest lag of the correlation tests.")
    plot: bool = Field(True, description="Draw real vs predicted values over the chained episodes (PNG).")

    @model_validator(mode="after")
    def _list_needs_episode_column(self) -> ValidateParams:
        if self.episode is None and isinstance(self.episodes, list):
            raise ValueError("a list of validation episodes needs an episode column (episode is null)")
        if self.episode is None and isinstance(self.episodes, EpisodeSplit) and self.episodes.by == "episodes":
            raise ValueError("episode is null: split with {by: rows}, or name the episode column")
        return self


def run_validate(inputs: dict[str, Any], params: ValidateParams, ctx: StageContext) -> dict[str, Table | pl.DataFrame]:
    """Validate the model set on the data's validation episodes."""
    models = _model_set(inputs["models"])
    data: Table = inputs["data"]
    if params.episode is not None and params.episode not in data.df.columns:
        raise DataError(
            f"no episode column {params.episode!r}; columns: {', '.join(data.df.columns)} "
            "(set episode: null for a table that is one recording)",
            source="data",
        )
    # remember each row's step in its episode before the split keeps only part of it
    group = pl.lit(0) if params.episode is None else pl.col(params.episode)
    full = data.df.with_columns(pl.int_range(pl.len()).over(group).alias(_POSITION))
    split = params.episodes
    if isinstance(split, EpisodeSplit):
        df = select_validation(full, params.episode, fraction=split.fraction, part=split.part, by=split.by)
    else:
        df = select_validation(full, params.episode, episodes=split)
    modes = MODES if params.mode == "both" else (params.mode,)
    try:
        result = validate(
            models,
            df,
            modes=modes,
            episode=params.episode,
            reference=params.reference,
            correlation_tests=params.correlation_tests,
            max_lag=params.max_lag,
            position=_POSITION,
        )
    except ValueError as exc:  # a model set that cannot be simulated, a bad reference
        raise DataError(str(exc), source="models") from None
    for note in result.notes:
        ctx.warn(note)
    ctx.metric("validation_rows", df.height)
    ctx.metric("segments", result.segments)
    for row in result.metrics.iter_rows(named=True):
        if row["against"] == row["output"]:
            for name in ("mae", "r2", "spearman"):
                ctx.metric(f"{row['output']}.{row['mode']}.{name}", row[name])
        else:
            ctx.metric(f"{row['output']}.{row['mode']}.spearman_vs_{row['against']}", row["spearman"])
    if result.residual_tests.height:
        failed = result.residual_tests.filter(~pl.col("passed"))
        ctx.metric("residual_tests_failed", failed.height)
    plot = pl.DataFrame(schema={"path": pl.String})
    if params.plot and result.predictions.height:
        path = plot_validation(
            result.predictions, ctx.files_dir / "validation.png", title=f"{ctx.stage_id}: real vs predicted"
        )
        plot = pl.DataFrame({"path": [str(path.resolve())]})
    meta = {"kind": "narmax.validation", "outputs": list(models), "modes": list(modes)}
    return {
        "metrics": Table(result.metrics, meta),
        "per_episode": Table(result.per_episode, meta),
        "predictions": Table(result.predictions, meta),
        "residual_tests": Table(result.residual_tests, meta),
        "plot": Table(plot, meta, files=("path",)),
    }


def _model_set(tables: list[Table] | Table) -> dict[str, Model]:
    """Merge the model tables into one set; an output may be modelled only once."""
    if isinstance(tables, Table):
        tables = [tables]
    models: dict[str, Model] = {}
    for i, table in enumerate(tables):
        for out, model in models_from_table(table).items():
            if out in models:
                raise DataError(f"output {out!r} is modelled twice (in models[{i}] and an earlier table)", source=f"models[{i}]")
            models[out] = model
    if not models:
        raise DataError("no models to validate", source="models")
    return models


@hookimpl
def pipe_register_stages(register):
    register(
        StageSpec(
            name="narmax.validate",
            func=run_validate,
            params=ValidateParams,
            inputs=(
                Input("models", many=True, doc="model tables (narmax.ope); a table may hold several outputs"),
                Input("data", doc="the table to validate on: every variable the models use, an episode column"),
            ),
            outputs=("metrics", "per_episode", "predictions", "residual_tests", "plot"),
            version="1",
            doc=(
                "Validate NARMAX models: one-step-ahead and free-run prediction (coupled models, reset per "
                "episode), MAE+-SE, RMSE, RRSE, R^2, Spearman, Billings' residual correlation tests, a plot."
            ),
        )
    )
