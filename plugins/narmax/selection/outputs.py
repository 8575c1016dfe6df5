"""One selection per output: from an R factor of ``[X Y]`` or from a candidate table.

:func:`select_from_r` runs :func:`~plugins.narmax.selection.select.select_model` on each
output's column of an R factor; :func:`select_from_table` builds that factor from a
``narmax.regressors`` table (chunked TSQR, in memory or from a stored scan) or, when the
cost model of :func:`choose_algorithm` says it is cheaper, runs the direct forward pass on
the candidate matrix itself.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.estimation.columns import dense_columns
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.estimation.tsqr_scan import lazy_r_factor
from plugins.narmax.selection.select import select_model
from plugins.narmax.types import Rules, Selection

ALGORITHMS = ("auto", "tsqr", "direct")

# Cost model behind algorithm="auto" (seconds on one core, measured with bench/bench_ope.py; it
# only decides speed, never results): a forward step of the direct algorithm reads the N x M
# candidate matrix once, memory-bound, plus a fixed Python/numpy overhead; the TSQR path is a
# compute-bound Householder QR of [X Y], then forward passes on an (M + o) x M factor.
_SECONDS_PER_ELEMENT_READ = 0.4e-9
_SECONDS_PER_STEP = 30e-6
_SECONDS_PER_QR_FLOP = 0.05e-9


def choose_algorithm(
    n_rows: int, n_candidates: int, n_outputs: int, rules: Rules, *, algorithm: str = "auto", chunk_rows: int = 50_000,
) -> str:
    """Which forward-pass algorithm ``select_from_table`` runs: ``"tsqr"`` or ``"direct"``.

    ``direct`` (left-looking FROLS on the candidate matrix itself, see
    ``frols.py``) costs one pass over ``N x M`` numbers per selected term and
    output; ``tsqr`` costs a QR of ``[X Y]`` (``2 N (M + o)^2`` flops) shared
    by every output, criterion and pruning pass, and is the one that runs
    chunk by chunk in bounded memory. ``auto`` takes ``direct`` only when the
    table is a single chunk, there is no pruning, and the cost model says it
    is cheaper: few terms out of many candidates. Both give the same terms
    and coefficients to round-off (tested).
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {', '.join(ALGORITHMS)}. Got {algorithm!r}")
    if algorithm != "auto":
        return algorithm
    if rules.prune != "none" or n_rows > chunk_rows:
        return "tsqr"
    depth = min(rules.n_terms if rules.criterion == "n_terms" and rules.n_terms else rules.max_terms, n_candidates)
    steps = n_outputs * (depth + 2)
    direct = steps * (n_rows * n_candidates * _SECONDS_PER_ELEMENT_READ + _SECONDS_PER_STEP)
    tsqr = 2.0 * n_rows * (n_candidates + n_outputs) ** 2 * _SECONDS_PER_QR_FLOP + steps * _SECONDS_PER_STEP
    return "direct" if direct < tsqr else "tsqr"


def select_from_r(
    R: np.ndarray,
    candidates: Sequence[str],
    outputs: Sequence[str],
    n_rows: int,
    rules: Rules,
    *,
    only: Sequence[str] | None = None,
) -> list[Selection]:
    """One selection per output from the R factor of ``[X Y]`` (columns: candidates, then outputs).

    ``only`` picks a subset of ``outputs`` (in its order).
    """
    m = len(candidates)
    index = {out: j for j, out in enumerate(outputs)}
    return [replace(select_model(R[:, :m], R[:, m + index[out]], list(candidates), n_rows, output=out,
                                 rules=rules, norms2=None), algorithm="tsqr")
            for out in (only or outputs)]


def select_from_table(
    df: pl.DataFrame,
    candidates: Sequence[str],
    outputs: Sequence[str],
    rules: Rules,
    *,
    chunk_rows: int = 50_000,
    map_fn: Callable[[Callable, list], list] | None = None,
    algorithm: str = "auto",
) -> list[Selection]:
    """Identify one model per output from a candidate table (``narmax.regressors`` output).

    With ``tsqr``, one TSQR of ``[X Y]`` serves every output; with
    ``direct``, each output's forward pass reads the candidate matrix
    (see :func:`choose_algorithm`).
    """
    candidates, outputs = list(candidates), list(outputs)
    lazy = isinstance(df, pl.LazyFrame)  # a scan of the stored table: TSQR reads it chunk by chunk
    n_rows = df.select(pl.len()).collect().item() if lazy else df.height
    if n_rows == 0:
        raise InputError("the regressor table has no rows", source="regressor table")
    m = len(candidates)
    used = choose_algorithm(n_rows, m, len(outputs), rules, algorithm=algorithm, chunk_rows=chunk_rows)
    if lazy and used == "tsqr":
        R = lazy_r_factor(df, n_rows, [*candidates, *outputs], chunk_rows, map_fn)
        return select_from_r(R, candidates, outputs, n_rows, rules)
    df = df.collect() if lazy else df
    if used == "direct":
        (X, norms2), (Y, _) = dense_columns(df, candidates), dense_columns(df, outputs)
        pairs = [(X, Y[:, j]) for j in range(len(outputs))]
    else:
        R = r_factor(df, [*candidates, *outputs], chunk_rows, map_fn)
        norms2 = None
        pairs = [(R[:, :m], R[:, m + j]) for j in range(len(outputs))]
    return [
        replace(select_model(A, b, candidates, df.height, output=out, rules=rules, norms2=norms2), algorithm=used)
        for (A, b), out in zip(pairs, outputs, strict=True)
    ]
