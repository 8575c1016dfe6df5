"""Stages of the table plugin: ``table.resample``, ``table.join`` and ``table.split``."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from pipeline import Params, StageContext, Table, data_errors
from plugins.errors import InputError
from plugins.table.join import asof_join
from plugins.table.resample import resample
from plugins.table.split import split_table


class ResampleParams(Params):
    """Parameters of table.resample."""

    rate: float = Field(
        gt=0,
        description="Output rate in Hz (4 for the paper's 0.25 s step). Ticks t0 + round(k * 1e9 "
        "/ rate) ns from each group's first time t0, up to its last.",
    )
    rule: Literal["latest", "mean"] = Field(
        "latest",
        description="latest: every column from the last row at or before the tick (one exactly "
        "on it counts). mean: numeric and list columns averaged over (previous tick, tick] "
        "(NaN/null left out, inf kept), other columns the window's first value; an empty "
        "window is a row of nulls (counted in empty_windows).",
    )
    time: str = Field("t", description="Time column: float seconds or integer nanoseconds.")
    by: str | None = Field(
        "episode", description="Group column, resampled group by group; null: one group."
    )
    resolution: float = Field(
        1e-6,
        gt=0,
        description="Float times are rounded to this (s) before comparing with the grid, so "
        "float noise (~0.2 us on epoch stamps) cannot move a sample off its tick.",
    )


@data_errors(InputError)
def table_resample(inputs: dict[str, Table], params: ResampleParams, ctx: StageContext) -> Table:
    """Resample a time-indexed table to a fixed rate within each group (latest or window mean)."""
    table = inputs["table"]
    try:
        out, stats = resample(
            table.df, params.rate, params.rule, params.time, params.by, params.resolution
        )
    except InputError as exc:  # name the input table: the library does not know it
        raise InputError(exc.detail, source=table.source or "input table", where=exc.where) from None
    for key in ("rows_in", "rows_out", "empty_windows", "groups", "unordered", "duplicates"):
        ctx.metric(key, getattr(stats, key))
    if stats.unordered:
        ctx.warn(
            f"{stats.unordered} row(s) go back in time (first: {stats.first_unordered}); rows are sorted "
            "by time, so each group's grid starts at its earliest time: check the log for a glitched stamp"
        )
    if stats.duplicates:
        ctx.warn(
            f"{stats.duplicates} row(s) repeat an earlier time (first: {stats.first_duplicate}); "
            f"rule {params.rule}: " + ("the last of them in the input's order is used" if params.rule == "latest"
                                       else "they are averaged together")
        )
    if stats.empty_windows:
        ctx.warn(
            f"{stats.empty_windows} of {stats.rows_out} windows hold no sample at {params.rate} Hz "
            "(rule: mean): their rows are null"
        )
    meta = {**table.meta, "resampled": {"rate": params.rate, "rule": params.rule}}
    return Table(out, meta=meta)


class JoinParams(Params):
    """Parameters of table.join."""

    time: str = Field("t", description="Time column of both tables: float seconds or integer ns.")
    by: str | None = Field(
        "episode",
        description="Group column of both tables: rows match only within one group; null: one "
        "group. `source` (the file read) matches the rows of one bag whatever its episodes.",
    )
    tolerance: float | None = Field(
        None, gt=0,
        description="Largest age in seconds of the right row (the latest at or before the left "
        "row's time); older or none: null, counted in rows_unmatched. Null: no limit.",
    )
    columns: list[str] | None = Field(
        None,
        description="Right-table columns to bring in; null: all but `time` and `by`. One the "
        "left table has too (`source`, `t_ns` of two ingest tables) comes in with `suffix`.",
    )
    suffix: str = Field(
        "_right", min_length=1,
        description="Appended to a right column whose name the left table has too "
        "(`source` -> `source_right`); the left's own column is kept as it is.",
    )
    resolution: float = Field(
        1e-6, gt=0, description="Float times are rounded to this (s) before comparing."
    )


@data_errors(InputError)
def table_join(inputs: dict[str, Table], params: JoinParams, ctx: StageContext) -> Table:
    """As-of join: each left row gets the right table's latest row at or before its time."""
    left, right = inputs["left"], inputs["right"]
    try:
        out, stats = asof_join(left.df, right.df, params.time, params.by, params.tolerance,
                               params.columns, params.resolution, params.suffix)
    except InputError as exc:
        where = f"{left.source or 'left'} join {right.source or 'right'}"
        raise InputError(exc.detail, source=where, where=exc.where) from None
    ctx.metric("rows", stats.rows)
    ctx.metric("rows_unmatched", stats.unmatched)
    if stats.groups_without_right:
        names = ", ".join(stats.groups_without_right[:10])
        ctx.warn(f"{len(stats.groups_without_right)} {params.by} value(s) of the left table have no "
                 f"rows in the right one ({names}): their right columns are null; check that both "
                 "tables name episodes alike, or join `by: source`")
    if stats.unmatched:
        rule = "at or before" + (f", at most {params.tolerance:g} s older" if params.tolerance else "")
        ctx.warn(f"{stats.unmatched} of {stats.rows} rows have no right row ({rule}): null there")
    return Table(out, meta={**left.meta, "joined": {"right": right.source, "by": params.by,
                                                     "tolerance": params.tolerance}})


class SplitParams(Params):
    """Parameters of table.split."""

    how: Literal["episodes", "fraction", "time"] = Field(
        description="episodes: hold out the episodes named in `episodes`; fraction: hold out "
        "floor(fraction * n + 0.5) of the n episodes; time: hold out the `fraction` of each "
        "episode's time span at its `part` end (splits a single recording)."
    )
    fraction: float | None = Field(
        None, gt=0, lt=1,
        description="Share held out: of the episodes (how: fraction) or of each episode's time "
        "span (how: time).",
    )
    episodes: list[str] | None = Field(
        None, min_length=1, description="Episode names held out (how: episodes)."
    )
    part: Literal["last", "first"] = Field(
        "last", description="Which end is held out: the last episodes / the end of each episode, "
        "or the first."
    )
    by: str = Field("episode", description="Episode column.")
    time: str = Field("t", description="Time column (how: time).")

    @model_validator(mode="after")
    def _settings(self) -> SplitParams:
        if self.how == "episodes" and not self.episodes:
            raise ValueError("how: episodes needs `episodes` (the names to hold out)")
        if self.how != "episodes" and self.fraction is None:
            raise ValueError(f"how: {self.how} needs `fraction` (the share to hold out, 0 < f < 1)")
        if self.how != "episodes" and self.episodes:
            raise ValueError(f"`episodes` is only read with how: episodes (how is {self.how})")
        return self


@data_errors(InputError)
def table_split(inputs: dict[str, Table], params: SplitParams, ctx: StageContext) -> dict[str, Table]:
    """Split a table into `train` and `valid` rows by episodes, a share of them, or time."""
    table = inputs["table"]
    try:
        res = split_table(table.df, params.how, params.by, params.time, params.fraction,
                          params.episodes, params.part)
    except InputError as exc:
        raise InputError(exc.detail, source=table.source or "input table", where=exc.where) from None
    for name, df in (("train", res.train), ("valid", res.valid)):
        ctx.metric(f"rows_{name}", df.height)
    ctx.metric("episodes_train", len(res.train_episodes))
    ctx.metric("episodes_valid", len(res.valid_episodes))
    rule = params.model_dump(exclude={"by", "time"}, exclude_none=True)

    def meta(part: str, episodes: list[str]) -> dict:
        ranges = {e: r[part] for e, r in res.time_ranges.items() if part in r}
        return {**table.meta, "split": {**rule, "side": part, "episodes": episodes,
                                        **({"time_ranges": ranges} if ranges else {})}}

    return {"train": Table(res.train, meta=meta("train", res.train_episodes)),
            "valid": Table(res.valid, meta=meta("valid", res.valid_episodes))}
