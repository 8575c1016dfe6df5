"""Candidate polynomial NARX terms: which monomials exist, and their values per sample.

The candidates of degree ``l`` are every monomial of total degree ``0..l``
(``0`` being the constant, when wanted) over the *base regressors*: each
output at its output lags, then each input at its input lags, in that order.
For the paper's static sector model (11 inputs, lag 0, degree 2) that is
``C(11 + 2, 2) = 78`` candidates. With several outputs every output's lags are
base regressors of every output (coupled models such as ``d, alpha, beta``),
so all outputs share one candidate matrix.

Lags never cross episode boundaries: an episode of ``n`` rows contributes
its rows ``k = max_lag .. n-1``. A row is dropped, and counted, when its
target or any value a candidate reads (current or lagged) is null, NaN or
infinite; the caller reports the count.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import combinations_with_replacement
from math import comb

import polars as pl

from pipeline import DataError
from plugins.narmax.terms import format_term


def normalise_lags(lags: int | Sequence[int], *, first: int, what: str) -> tuple[int, ...]:
    """Lags as a sorted tuple: an int ``n`` means ``first..n``, a list is taken as given.

    ``first`` is 0 for inputs (``u(k)`` is a regressor) and 1 for outputs
    (``y(k)`` is the target). Raises ``ValueError`` echoing a bad value.
    """
    if isinstance(lags, int):
        if lags < 0:
            raise ValueError(f"{what} must be >= 0 or a list of lags. Got {lags}")
        return tuple(range(first, lags + 1))
    out = tuple(sorted({int(x) for x in lags}))
    if any(x < first for x in out):
        raise ValueError(f"{what} must all be >= {first}. Got {list(lags)}")
    return out


@dataclass(frozen=True)
class CandidateSpec:
    """The candidate set: base regressors and the degree of the polynomial expansion."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    degree: int
    input_lags: tuple[int, ...]
    output_lags: tuple[int, ...]
    constant: bool = True

    @classmethod
    def build(
        cls,
        inputs: Sequence[str],
        outputs: str | Sequence[str],
        degree: int,
        input_lags: int | Sequence[int] = 0,
        output_lags: int | Sequence[int] = 0,
        constant: bool = True,
    ) -> CandidateSpec:
        """Normalise user-facing lag and output arguments (see :func:`normalise_lags`)."""
        outs = (outputs,) if isinstance(outputs, str) else tuple(outputs)
        if degree < 1:
            raise ValueError(f"degree must be >= 1. Got {degree}")
        spec = cls(
            inputs=tuple(inputs),
            outputs=outs,
            degree=int(degree),
            input_lags=normalise_lags(input_lags, first=0, what="input_lags"),
            output_lags=normalise_lags(output_lags, first=1, what="output_lags"),
            constant=constant,
        )
        overlap = set(spec.outputs) & set(spec.inputs)
        if overlap:
            raise ValueError(
                f"{sorted(overlap)} are both inputs and outputs; an output's past values are "
                "candidates through output_lags"
            )
        if not spec.base:
            raise ValueError("no base regressors: give inputs with input_lags, or output_lags > 0")
        return spec

    @property
    def base(self) -> list[tuple[str, int]]:
        """Base regressors ``(variable, lag)``: outputs' lags first, then inputs' lags."""
        return [(y, lag) for y in self.outputs for lag in self.output_lags] + [
            (u, lag) for u in self.inputs for lag in self.input_lags
        ]

    @property
    def max_lag(self) -> int:
        return max([lag for _, lag in self.base], default=0)

    @property
    def monomials(self) -> list[tuple[int, ...]]:
        """Each candidate as indices into :attr:`base` (``()`` the constant), by degree."""
        n = len(self.base)
        out: list[tuple[int, ...]] = [()] if self.constant else []
        for d in range(1, self.degree + 1):
            out += list(combinations_with_replacement(range(n), d))
        return out

    @property
    def names(self) -> list[str]:
        """Candidate term names, e.g. ``1``, ``u1(k)``, ``u3(k)*u11(k)``, ``y(k-1)^2``."""
        base = self.base
        return [format_term([base[i] for i in mono]) for mono in self.monomials]

    def count(self) -> int:
        """Number of candidates, ``C(n_base + degree, degree)`` with the constant."""
        n = len(self.base)
        return comb(n + self.degree, self.degree) - (0 if self.constant else 1)

    def meta(self) -> dict:
        return {
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "degree": self.degree,
            "input_lags": list(self.input_lags),
            "output_lags": list(self.output_lags),
            "constant": self.constant,
            "max_lag": self.max_lag,
        }


def candidate_terms(
    inputs: Sequence[str],
    outputs: str | Sequence[str],
    degree: int,
    input_lags: int | Sequence[int] = 0,
    output_lags: int | Sequence[int] = 0,
    constant: bool = True,
) -> list[str]:
    """The candidate term names for these settings, in candidate order."""
    return CandidateSpec.build(inputs, outputs, degree, input_lags, output_lags, constant).names


@dataclass(frozen=True)
class RegressorMatrix:
    """The candidate matrix as a table, plus how many rows had missing values."""

    df: pl.DataFrame  # episode, k, one column per output, one per candidate
    candidates: list[str]
    n_dropped: int
    dropped_episodes: dict[str, int]  # episode (as text) -> rows dropped


def build_regressors(
    data: pl.DataFrame,
    spec: CandidateSpec,
    episode: str = "episode",
    source: str = "input table",
) -> RegressorMatrix:
    """Evaluate every candidate term on every usable row.

    Parameters
    ----------
    data:
        One row per sample, in time order within each episode; numeric
        columns for every input and output.
    spec:
        The candidate set.
    episode:
        Column separating episodes; when absent, the table is one episode
        (``episode`` = 0 in the result).

    Returns
    -------
    RegressorMatrix
        ``df`` has columns ``episode``, ``k`` (row index within the episode,
        counted before dropping), the outputs, then the candidates (float64).
    """
    used = list(dict.fromkeys([*spec.outputs, *spec.inputs]))
    missing = [c for c in used if c not in data.columns]
    if missing:
        raise DataError(
            f"missing column(s) {', '.join(missing)}; the table has {', '.join(data.columns)}",
            source=source,
        )
    for c in used:
        if not data.schema[c].is_numeric():
            raise DataError(f"column {c!r} must be numeric, got {data.schema[c]}", source=source)

    lf = data.lazy()
    if episode in data.columns:
        ep = pl.col(episode)
    else:
        lf = lf.with_columns(pl.lit(0, dtype=pl.Int64).alias(episode))
        ep = pl.col(episode)
    base = spec.base
    lagged = [
        pl.col(name).cast(pl.Float64).shift(lag).over(ep).alias(f"__b{i}") for i, (name, lag) in enumerate(base)
    ]
    lf = lf.with_columns(pl.int_range(pl.len(), dtype=pl.Int64).over(ep).alias("k"), *lagged)
    lf = lf.filter(pl.col("k") >= spec.max_lag)
    checked = [pl.col(y).cast(pl.Float64) for y in spec.outputs] + [pl.col(f"__b{i}") for i in range(len(base))]
    ok = pl.all_horizontal([c.is_not_null() & c.is_finite() for c in checked])
    lf = lf.with_columns(ok.alias("__ok"))
    full = lf.collect()
    bad = full.filter(~pl.col("__ok"))
    dropped = {str(r[episode]): int(r["len"]) for r in bad.group_by(episode, maintain_order=True).len().iter_rows(named=True)}

    names = spec.names
    cols: list[pl.Expr] = []
    for name, mono in zip(names, spec.monomials, strict=True):
        expr = pl.lit(1.0, dtype=pl.Float64) if not mono else pl.col(f"__b{mono[0]}")
        for i in mono[1:]:
            expr = expr * pl.col(f"__b{i}")
        cols.append(expr.alias(name))
    out = full.lazy().filter(pl.col("__ok")).select(
        ep, pl.col("k"), *[pl.col(y).cast(pl.Float64) for y in spec.outputs], *cols
    ).collect()
    return RegressorMatrix(out, names, bad.height, dropped)
