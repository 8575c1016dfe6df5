"""Which rows a model was trained on, and whether validation rows overlap them.

``narmax.ope`` records in the model's metadata (``trained_on``) the episodes and step ranges
(``k``, the row's position in its episode, as ``narmax.regressors`` numbers it) of the rows it
was fitted to: one entry per episode with the first and last step and the row count, and, when
the data had a time column (``narmax.regressors``' ``time``, ``t`` by default), the first and
last time of those rows (``t_min``, ``t_max``, ``time``: the column's name).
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


def trained_ranges(df: pl.DataFrame | pl.LazyFrame, episode: str = "episode",
                   times: Sequence[Mapping] | None = None) -> list[dict]:
    """Per episode of a regressor table: ``{"episode", "k_min", "k_max", "rows"}`` (empty without a ``k`` column).

    ``times`` (:func:`time_spans` of the same rows, from the regressor table's metadata) adds
    ``t_min``, ``t_max`` and ``time`` to the entries of the episodes it covers.
    """
    lf = df.lazy() if isinstance(df, pl.DataFrame) else df
    names = lf.collect_schema().names()
    if "k" not in names:
        return []
    group = pl.col(episode).cast(pl.String) if episode in names else pl.lit("0")
    out = (lf.group_by(group.alias("episode"), maintain_order=True)
           .agg(k_min=pl.col("k").min(), k_max=pl.col("k").max(), rows=pl.len()).head(MAX_EPISODES).collect())
    by_episode = {str(t["episode"]): t for t in times or ()}
    return [{**r, **{k: v for k, v in by_episode.get(r["episode"], {}).items() if k != "episode"}}
            for r in out.to_dicts()]


def time_spans(data: pl.DataFrame, regressors: pl.DataFrame, episode: str, time: str | None) -> list[dict]:
    """Per episode, the first and last ``time`` of the rows of ``data`` a regressor table kept.

    ``regressors`` has ``episode`` and ``k`` (the row's position in its episode of ``data``, as
    ``narmax.regressors`` numbers it). Empty when ``data`` has no numeric ``time`` column.
    """
    if time is None or time not in data.columns or not data.schema[time].is_numeric() or "k" not in regressors.columns:
        return []
    has_episode = episode in data.columns
    group = pl.col(episode).cast(pl.String) if has_episode else pl.lit("0")
    stamped = data.select(group.alias("__ep"), pl.int_range(pl.len()).over(group).cast(pl.Int64).alias("k"),
                          pl.col(time).cast(pl.Float64).alias("__t"))
    kept = regressors.select((pl.col(episode).cast(pl.String) if has_episode else pl.lit("0")).alias("__ep"),
                             pl.col("k").cast(pl.Int64))
    spans = (kept.join(stamped, on=["__ep", "k"], how="left")
             .group_by("__ep", maintain_order=True)
             .agg(t_min=pl.col("__t").min(), t_max=pl.col("__t").max()).head(MAX_EPISODES))
    return [{"episode": e, "t_min": lo, "t_max": hi, "time": time}
            for e, lo, hi in spans.iter_rows() if lo is not None and hi is not None]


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
