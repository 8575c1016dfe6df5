"""The R factor of ``[X Y]`` from an in-memory candidate table, chunk by chunk on the executor.

Identification works on this factor (see ``selection/select.py``): it has the inner
products of every candidate and output column. ``estimation/tsqr_scan.py`` is its
lazy twin for a stored table; ``estimation/fused.py`` builds the chunks from the data.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl

from plugins.narmax.estimation.columns import check_finite
from plugins.narmax.estimation.tsqr import chunk_r, combine_r

BATCH_CHUNKS = 8  # chunks converted to numpy and sent to the executor at a time


@dataclass(frozen=True)
class Chunk:
    """Rows ``offset .. offset + len(values)`` of ``[X Y]``: a picklable work item."""

    offset: int
    values: np.ndarray  # (rows, M + n_outputs) float64


def chunk_r_factor(chunk: Chunk) -> np.ndarray:
    """R factor of one chunk (module level and numpy only, so it runs in a forked process pool)."""
    return chunk_r(chunk.values)


def _chunk(df: pl.DataFrame, columns: Sequence[str], offset: int, rows: int, source: str) -> Chunk:
    a = df.slice(offset, rows)[list(columns)].to_numpy().astype(np.float64, copy=False)
    check_finite(a, columns, offset, source)
    return Chunk(offset, a)


def r_factor(
    df: pl.DataFrame,
    columns: Sequence[str],
    chunk_rows: int,
    map_fn: Callable[[Callable, list], list] | None = None,
    source: str = "regressor table",
) -> np.ndarray:
    """The R factor of ``df[columns]`` from chunks of ``chunk_rows`` rows.

    The table is converted to numpy here, ``BATCH_CHUNKS`` chunks at a time
    (bounded extra memory), and the chunks' QRs run through ``map_fn`` (the
    stage's ``ctx.map``); workers see only numpy arrays, never polars, which
    is not safe to use after ``fork``. Each batch's R factors are merged at
    once, so at most ``BATCH_CHUNKS + 1`` R factors are alive.
    """
    run = map_fn or (lambda f, xs: [f(x) for x in xs])
    columns = list(columns)
    offsets = list(range(0, max(df.height, 1), chunk_rows))
    merged: list[np.ndarray] = []
    for b in range(0, len(offsets), BATCH_CHUNKS):
        batch = [_chunk(df, columns, o, chunk_rows, source) for o in offsets[b : b + BATCH_CHUNKS]]
        merged = [combine_r([*merged, *run(chunk_r_factor, batch)])]
    return merged[0]
