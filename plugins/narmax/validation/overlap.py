"""Which rows a model was trained on, and whether validation rows overlap them.

``narmax.ope`` records in the model's metadata (``trained_on``) the episodes and step ranges
(``k``, the row's position in its episode, as ``narmax.regressors`` numbers it) of the rows it
was fitted to: one entry per episode with the first and last step and the row count, and, when
the data had a time column (``narmax.regressors``' ``time``, ``t`` by default, which it carries
into the regressor table), the first and last time of those rows (``t_min``, ``t_max``, ``time``:
the column's name).
``narmax.validate`` warns when rows it validates on fall inside those ranges, since a model
judged on its own training data looks better than it is (issue 21).

Rows are matched by **time** when both sides have it: a step index is only a position in the
table it was counted in, and the two halves of a ``table.split how: time`` both number their
steps from 0, so matching steps warned on every disjoint time split (issue 31). Steps are
compared only when there is no time (a table without a ``t`` column), where they are right as
long as both tables number the rows of the same recording. The ranges are coarse: an episode
trained on 0..99 and 200..299 records 0..299, so a warning may name rows in a gap; it never
misses an overlap.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import polars as pl

#: At most this many episodes are recorded (the rest are summarised by a count).
MAX_EPISODES = 1000


def trained_ranges(df: pl.DataFrame | pl.LazyFrame, episode: str = "episode", time: str | None = None) -> list[dict]:
    """Per episode of a regressor table: ``{"episode", "k_min", "k_max", "rows"}`` (empty without a ``k`` column).

    With a numeric ``time`` column (:func:`with_time`) the entries add ``t_min``, ``t_max`` and ``time``.
    """
    lf = df.lazy() if isinstance(df, pl.DataFrame) else df
    schema = lf.collect_schema()
    names = schema.names()
    if "k" not in names:
        return []
    group = pl.col(episode).cast(pl.String) if episode in names else pl.lit("0")
    timed = time is not None and time in names and schema[time].is_numeric()
    aggs = [pl.col("k").min().alias("k_min"), pl.col("k").max().alias("k_max"), pl.len().alias("rows")]
    if timed:
        aggs += [pl.col(time).cast(pl.Float64).min().alias("t_min"), pl.col(time).cast(pl.Float64).max().alias("t_max")]
    out = lf.group_by(group.alias("episode"), maintain_order=True).agg(aggs).head(MAX_EPISODES).collect()
    rows = out.to_dicts()
    if timed:
        rows = [{**r, "time": time} if r["t_min"] is not None else
                {k: v for k, v in r.items() if k not in ("t_min", "t_max")} for r in rows]
    return rows


def with_time(data: pl.DataFrame, regressors: pl.DataFrame, episode: str, time: str | None) -> tuple[pl.DataFrame, str | None]:
    """A regressor table with each row's ``time`` from ``data`` (joined on episode and ``k``), and the column's name.

    ``regressors`` has ``episode`` and ``k`` (the row's position in its episode of ``data``, as
    ``narmax.regressors`` numbers it). Unchanged, with None, when ``data`` has no numeric ``time``
    column; a time column that is already there (an output named ``t``) is kept as it is. The
    time travels as a column, not as metadata, so that slices of a table stay row-local.
    """
    if time is None or time not in data.columns or not data.schema[time].is_numeric() or "k" not in regressors.columns:
        return regressors, None
    if time in regressors.columns:
        return regressors, time
    has_episode = episode in data.columns
    group = pl.col(episode) if has_episode else pl.lit(0, dtype=regressors.schema.get(episode, pl.Int64))
    stamped = data.select(group.alias("__ep"), pl.int_range(pl.len()).over(group).cast(pl.Int64).alias("__k"),
                          pl.col(time).cast(pl.Float64))
    left = regressors.with_columns(pl.col(episode).alias("__ep"), pl.col("k").cast(pl.Int64).alias("__k"))
    stamped = stamped.with_columns(pl.col("__ep").cast(left.schema["__ep"]))
    out = left.join(stamped, on=["__ep", "__k"], how="left", maintain_order="left").drop("__ep", "__k")
    return out, time


def overlap_note(trained_on: Sequence[Mapping] | None, df: pl.DataFrame, episode: str | None, position: str,
                 model: str = "model") -> str | None:
    """A warning when rows of ``df`` lie in the ranges a model was trained on.

    By time when the entry has ``t_min``/``t_max`` and ``df`` has its ``time`` column, else by the
    rows' positions in column ``position`` (see the module docstring).
    """
    if not trained_on:
        return None
    ep = pl.col(episode).cast(pl.String) if episode is not None and episode in df.columns else pl.lit("0")
    hits = []
    for r in trained_on:
        if r.get("time") in df.columns and r.get("t_min") is not None:
            inside = pl.col(r["time"]).cast(pl.Float64).is_between(r["t_min"], r["t_max"])
            where = f"t {r['t_min']:.3f}..{r['t_max']:.3f}"
        else:
            inside, where = pl.col(position).is_between(r["k_min"], r["k_max"]), f"steps {r['k_min']}..{r['k_max']}"
        rows = df.filter((ep == str(r["episode"])) & inside)
        if rows.height:
            hits.append(f"{r['episode']} ({rows.height} rows in {where})")
    if not hits:
        return None
    shown = ", ".join(hits[:5]) + (f" and {len(hits) - 5} more episodes" if len(hits) > 5 else "")
    return (f"the validation rows overlap the data {model} was trained on: {shown}; a model judged on its training "
            "data looks better than it is: validate on other episodes or time blocks")
