"""The ``laser.coarse_code``, ``door.features`` and ``door.plot`` stages: parameters and functions.

The first two add columns to the scan rows they get (ingest's output: ``ranges`` plus
the scan geometry ``angle_min``, ``angle_increment``, ``range_max``). The
numerical work is in ``coarse.py`` and ``door.py``; these wrappers pick the
rows, split them by scan geometry and into chunks, and report counts.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import polars as pl
from pydantic import Field, model_validator

from pipeline import DataError, Params, StageContext, Table, data_errors
from plugins.errors import InputError
from plugins.laser.coding_params import SectorCodingParams
from plugins.laser.door import detect_doors
from plugins.laser.door_checks import (
    below_range_min_as_no_return,
    door_jumps,
    pose_columns,
    range_min_groups,
)
from plugins.laser.door_plot import plot_door_scans
from plugins.laser.scans import geometry_groups, ranges_matrix


class CoarseCodeParams(SectorCodingParams, Params):
    """Parameters of laser.coarse_code."""

    column: str = Field("ranges", description="The list column holding each scan's ranges.")
    prefix: str = Field(
        "u", min_length=1, description="Output columns are prefix1..prefixN (u1 the rightmost)."
    )
    drop_ranges: bool = Field(False, description="Leave the ranges column out of the output.")
    chunk_rows: int = Field(20_000, gt=0, description="Rows processed at once (bounds memory).")


def _source(table: Table) -> str:
    return str(getattr(table, "source", None) or "input scans")


def _geometry(chunk: pl.DataFrame, params: CoarseCodeParams, source: str) -> np.ndarray:
    """Per row ``(angle_min, angle_increment, range_max)``: what the coding needs of each scan."""
    n = chunk.height
    has_angles = all(c in chunk.columns for c in ("angle_min", "angle_increment"))
    if params.fov is not None and not has_angles:
        raise DataError(
            "fov needs the scan geometry, but there is no angle_min/angle_increment column",
            source=source,
            where="laser.coarse_code fov",
        )
    if has_angles:
        a0 = chunk["angle_min"].cast(pl.Float64).to_numpy()
        da = chunk["angle_increment"].cast(pl.Float64).to_numpy()
        if params.fov is not None and (np.isnan(a0).any() or np.isnan(da).any()):
            row = int(np.flatnonzero(np.isnan(a0) | np.isnan(da))[0])
            raise DataError("angle_min/angle_increment is null", source=source, where=f"row {row}")
        a0, da = np.nan_to_num(a0), np.nan_to_num(da)
    else:
        a0 = da = np.zeros(n)
    if params.range_max is not None:
        rmax = np.full(n, params.range_max)
    elif "range_max" in chunk.columns:
        rmax = chunk["range_max"].cast(pl.Float64).fill_null(4.0).to_numpy()
    else:
        rmax = np.full(n, 4.0)
    return np.column_stack([a0, da, rmax])


@data_errors(InputError)
def laser_coarse_code(
    inputs: dict[str, Table], params: CoarseCodeParams, ctx: StageContext
) -> Table:
    """Reduce each scan's beams to sector statistics: columns u1..u11 added to the scan rows."""
    table = inputs["scans"]
    df, source = table.df, _source(table)
    coding = params.coding()
    names = [f"{params.prefix}{k + 1}" for k in range(params.sectors)]
    out = np.empty((df.height, params.sectors), dtype=np.float64)
    splits: list[dict] = []
    starts = range(0, df.height, params.chunk_rows)
    for start in ctx.progress(starts, total=len(starts), desc="coarse code"):
        chunk = df.slice(start, params.chunk_rows)
        ranges = below_range_min_as_no_return(chunk, ranges_matrix(chunk, params.column, source))  # (m, beams)
        geometry = _geometry(chunk, params, source)  # (m, 3)
        keys, inverse = np.unique(geometry, axis=0, return_inverse=True)
        for g, (a0, da, rmax) in enumerate(keys):
            rows = np.flatnonzero(inverse.ravel() == g)
            try:
                out[start + rows] = coding.apply(ranges[rows], a0, da, float(rmax))
                split = coding.describe(ranges.shape[1], a0, da, angles=da != 0)
            except InputError as exc:  # the coding does not fit this geometry: name the row
                where = f"column {params.column!r}, row {start + int(rows[0])}"
                raise InputError(exc.detail, source=source, where=where) from None
            if split not in splits:
                splits.append(split)
    result = df.drop(params.column) if params.drop_ranges else df
    result = result.with_columns(pl.Series(n, out[:, k]) for k, n in enumerate(names))
    ctx.metric("scans", df.height)
    ctx.metric("sectors", params.sectors)
    meta = {
        **table.meta,
        "sectors": params.sectors,
        "sector_columns": names,
        "coarse_code": splits[0] if len(splits) == 1 else splits,
    }
    return Table(result, meta=meta)


class DoorFeaturesParams(Params):
    """Parameters of door.features (those of plugins.laser.door.detect_doors)."""

    column: str = Field("ranges", description="The list column holding each scan's ranges.")
    jump: float = Field(
        0.3,
        gt=0,
        description="Range step (m) between neighbouring beams that counts as a jamb edge.",
    )
    min_width: float = Field(
        0.6, gt=0, description="Narrowest accepted opening between the jambs (m)."
    )
    max_width: float = Field(
        1.6, gt=0, description="Widest accepted opening between the jambs (m)."
    )
    fit_beams: int = Field(
        25, ge=2, description="Wall beams per side for the line fit that refines the jambs."
    )
    beyond: float = Field(
        0.1, ge=0, description="Beams in the opening must end this far (m) behind the jamb line."
    )
    range_min: float = Field(
        0.0, ge=0,
        description="Minimum valid range (m); beams below it, or below the scan's own range_min "
        "column (ingest's, from each LaserScan), count as no return.",
    )
    warn_jump: float = Field(
        0.5, gt=0,
        description="A step (consecutive detected scans of an episode) whose door moves by more than this (m) "
        "is a jump: another opening, not the same door. With a pose (x, y, theta) the door's centre is placed in "
        "the world frame, else its distance d is compared.",
    )
    warn_jump_share: float = Field(
        0.1, ge=0, le=1,
        description="Warn when more than this share of the steps are jumps: the features then "
        "follow whatever gap the walls leave, not one door.",
    )
    drop_ranges: bool = Field(False, description="Leave the ranges column out of the output.")
    chunk_rows: int = Field(4096, gt=0, description="Scans per work item (run on the executor).")

    @model_validator(mode="after")
    def _widths_ordered(self) -> DoorFeaturesParams:
        if self.min_width > self.max_width:
            raise ValueError(
                f"min_width must be <= max_width. Got {self.min_width} > {self.max_width}"
            )
        return self

    def detector_kwargs(self) -> dict[str, Any]:
        return self.model_dump(
            include={"jump", "min_width", "max_width", "fit_beams", "beyond", "range_min"}
        )


FEATURES = ("d1", "d2", "id1", "id2", "d", "alpha", "beta", "detected")


def detect_chunk(
    item: tuple[np.ndarray, tuple[float, float, float], dict[str, Any]],
) -> dict[str, np.ndarray]:
    """One work item of door.features: ``detect_doors`` on a block of scans sharing a geometry."""
    ranges, (angle_min, angle_increment, range_max), kwargs = item
    found = detect_doors(ranges, angle_min, angle_increment, range_max, **kwargs)
    return {k: np.atleast_1d(found[k]) for k in FEATURES}


@data_errors(InputError)
def door_features(
    inputs: dict[str, Table], params: DoorFeaturesParams, ctx: StageContext
) -> Table:
    """Find the door jambs in each scan: d1, d2, id1, id2, d, alpha, beta, detected."""
    table = inputs["scans"]
    df, source = table.df, _source(table)
    groups = list(geometry_groups(df, source))
    ranges = ranges_matrix(df, params.column, source)  # (n, beams)
    kwargs = params.detector_kwargs()
    items, rows = [], []
    for geometry, all_idx in groups:
        for range_min, idx in range_min_groups(df, all_idx, params.range_min):
            kw = {**kwargs, "range_min": range_min}
            for start in range(0, len(idx), params.chunk_rows):
                block = idx[start : start + params.chunk_rows]
                items.append((ranges[block], geometry, kw))
                rows.append(block)
    results = ctx.map(detect_chunk, items, desc="door features")
    n = df.height
    cols = {
        "d1": np.full(n, np.nan), "d2": np.full(n, np.nan),
        "id1": np.full(n, -1, dtype=np.int64), "id2": np.full(n, -1, dtype=np.int64),
        "d": np.full(n, np.nan), "alpha": np.full(n, np.nan), "beta": np.full(n, np.nan),
        "detected": np.zeros(n, dtype=bool),
    }  # fmt: skip
    for block, res in zip(rows, results, strict=True):
        for k in FEATURES:
            cols[k][block] = res[k]
    detected = cols["detected"]
    missing = ~detected
    series = [
        # undetected scans are flagged and left null: no made-up distances or angles
        pl.Series(k, cols[k]).scatter(np.flatnonzero(missing), None)
        for k in FEATURES[:-1]
    ] + [pl.Series("detected", detected)]
    result = df.drop(params.column) if params.drop_ranges else df
    result = result.with_columns(series)
    _report(ctx, df, detected)
    _report_jumps(ctx, params, cols["d"], cols["alpha"], detected, df)
    return Table(result, meta={**table.meta, "door_detector": kwargs})


def _report_jumps(ctx: StageContext, params: DoorFeaturesParams, d: np.ndarray, alpha: np.ndarray,
                  detected: np.ndarray, df: pl.DataFrame) -> None:
    pose = pose_columns(df)
    steps, jumps = door_jumps(d, detected, df["episode"] if "episode" in df.columns else None,
                              params.warn_jump, alpha, pose)
    ctx.metric("door_steps", steps)
    ctx.metric("door_jumps", jumps)
    if steps and jumps > params.warn_jump_share * steps:
        ctx.warn(
            f"the detected door jumps by more than {params.warn_jump:g} m between consecutive scans "
            f"{'(in the world frame, from the pose) ' if pose is not None else ''}"
            f"in {jumps} of {steps} steps ({100 * jumps / steps:.1f}%, more than "
            f"{100 * params.warn_jump_share:g}%): the features follow different openings, not one "
            "door; models of them mean little (draw some scans with door.plot; check "
            "min_width/max_width and jump, or model the response to commands instead)"
        )


def _report(ctx: StageContext, df: pl.DataFrame, detected: np.ndarray) -> None:
    n, n_missing = len(detected), int((~detected).sum())
    ctx.metric("scans", n)
    ctx.metric("detected", n - n_missing)
    ctx.metric("undetected", n_missing)
    ctx.metric("detected_fraction", (n - n_missing) / n if n else 0.0)
    if n_missing:
        where = ""
        if "episode" in df.columns:
            worst = (
                pl.DataFrame({"episode": df["episode"], "missing": ~detected})
                .group_by("episode")
                .agg(pl.col("missing").sum())
                .filter(pl.col("missing") > 0)
                .sort("missing", descending=True)
            )
            shown = ", ".join(f"{e} ({m})" for e, m in worst.head(5).iter_rows())
            more = f" and {worst.height - 5} more" if worst.height > 5 else ""
            where = f"; in episodes {shown}{more}"
        ctx.warn(
            f"no door detected in {n_missing} of {n} scans ({100 * n_missing / n:.1f}%): "
            f"detected = false, d/alpha/beta/d1/d2/id1/id2 null{where}"
        )


def merge_door_metrics(per_slice: list[dict[str, Any]]) -> dict[str, Any]:
    """door.features' metrics over the slices the engine ran it on (counts add up)."""
    n = sum(m["scans"] for m in per_slice)
    found = sum(m["detected"] for m in per_slice)
    return {"scans": n, "detected": found, "undetected": n - found,
            "detected_fraction": found / n if n else 0.0,
            **{k: sum(m.get(k, 0) for m in per_slice) for k in ("door_steps", "door_jumps")}}


class DoorPlotParams(Params):
    """Parameters of door.plot."""

    scans: int = Field(6, ge=1, le=24, description="Scans to draw, spread evenly over the table.")
    column: str = Field("ranges", description="Column holding the ranges.")


@data_errors(InputError)
def door_plot(inputs: dict[str, Table], params: DoorPlotParams, ctx: StageContext) -> Table:
    """Draw a few scans with the jambs and door centre door.features found in them (PNG)."""
    table = inputs["features"]
    df = table.df.collect() if isinstance(table.df, pl.LazyFrame) else table.df
    try:
        path = plot_door_scans(df, ctx.files_dir / "door_scans.png", params.scans, params.column)
    except InputError as exc:
        raise InputError(exc.detail, source=_source(table)) from None
    return Table(pl.DataFrame({"path": [str(path.resolve())]}), meta={"kind": "door.plot"}, files=("path",))
