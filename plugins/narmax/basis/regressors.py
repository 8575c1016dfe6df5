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

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import combinations_with_replacement
from math import comb

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.basis.functions import META_KEY as FUNCTIONS_KEY
from plugins.narmax.basis.functions import CandidateFunctions
from plugins.narmax.terms import _NAME as TERM_NAME
from plugins.narmax.terms import NOISE, format_term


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


MAX_CANDIDATES = 20_000  # default limit: 20,000 rows x 20,000 candidates is already 3.2 GB


def _lag_count(lags: int | Sequence[int], *, first: int) -> int:
    """How many lags ``normalise_lags`` would give, without expanding an int."""
    if isinstance(lags, int):
        return max(0, lags - first + 1) if lags >= 0 else 0
    return len({int(x) for x in lags})


@dataclass(frozen=True)
class CandidateSpec:
    """The candidate set: base regressors and the degree of the polynomial expansion."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    degree: int
    input_lags: tuple[int, ...]
    output_lags: tuple[int, ...]
    constant: bool = True
    functions: tuple[tuple[str, str], ...] = ()  # (name, formula), see plugins/narmax/basis/functions.py
    function_lags: tuple[tuple[int, ...], ...] = ()  # per function

    @classmethod
    def build(
        cls,
        inputs: Sequence[str],
        outputs: str | Sequence[str],
        degree: int,
        input_lags: int | Sequence[int] = 0,
        output_lags: int | Sequence[int] = 0,
        constant: bool = True,
        max_candidates: int | None = MAX_CANDIDATES,
        functions: Mapping[str, str] | FunctionBasis | None = None,
    ) -> CandidateSpec:
        """Normalise user-facing lag and output arguments (see :func:`normalise_lags`).

        ``functions`` (name -> formula) are further base variables, lagged at a
        :class:`FunctionBasis`'s ``lags``; by default (a mapping, or no ``lags``) a function that reads
        an output takes the output lags (it cannot be known at lag 0), any other the input lags.

        Settings that expand to more than ``max_candidates`` candidates are
        refused before anything is expanded (a lag of 10**9 or a degree of 50
        would otherwise exhaust memory building names); ``None`` lifts the limit.
        """
        outs = (outputs,) if isinstance(outputs, str) else tuple(outputs)
        check_variable_names([*outs, *inputs])
        basis = functions if isinstance(functions, FunctionBasis) else FunctionBasis(functions)
        if NOISE in outs or NOISE in tuple(inputs) or NOISE in (basis.formulas or {}):
            raise ValueError(
                f"{NOISE!r} cannot be an input or output, nor a function's name: {NOISE!r} is the one-step residual "
                "of NARMAX noise terms (e(k-1) in narmax.ope's noise_lags); rename the column"
            )
        if degree < 1:
            raise ValueError(f"degree must be >= 1. Got {degree}")
        fns = CandidateFunctions.parse(basis.formulas)
        f_lags = _function_lags(fns, outs, tuple(inputs), input_lags, output_lags, basis.lags)
        _check_count(len(tuple(inputs)), input_lags, outs, output_lags, f_lags, degree, constant, max_candidates)
        spec = cls(
            inputs=tuple(inputs),
            outputs=outs,
            degree=int(degree),
            input_lags=normalise_lags(input_lags, first=0, what="input_lags"),
            output_lags=normalise_lags(output_lags, first=1, what="output_lags"),
            constant=constant,
            functions=tuple(fns.texts.items()),
            function_lags=f_lags,
        )
        clash = sorted(set(fns.names) & (set(spec.outputs) | set(spec.inputs)))
        if clash:
            raise ValueError(f"function name(s) {clash} are also inputs or outputs; name the new variables apart")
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
        """Base regressors ``(variable, lag)``: outputs' lags first, then inputs', then functions'."""
        return (
            [(y, lag) for y in self.outputs for lag in self.output_lags]
            + [(u, lag) for u in self.inputs for lag in self.input_lags]
            + [(f, lag) for (f, _), lags in zip(self.functions, self.function_lags, strict=True) for lag in lags]
        )

    @property
    def candidate_functions(self) -> CandidateFunctions:
        return CandidateFunctions.parse(dict(self.functions))

    @property
    def max_lag(self) -> int:
        return max([lag for _, lag in self.base], default=0)

    @property
    def monomials(self) -> list[tuple[int, ...]]:
        """Each candidate as indices into :attr:`base` (``()`` the constant), by degree."""
        return list(self._monomials)

    @property
    def names(self) -> list[str]:
        """Candidate term names, e.g. ``1``, ``u1(k)``, ``u3(k)*u11(k)``, ``y(k-1)^2``."""
        return list(self._names)

    @cached_property
    def _monomials(self) -> tuple[tuple[int, ...], ...]:
        n = len(self.base)
        out: list[tuple[int, ...]] = [()] if self.constant else []
        for d in range(1, self.degree + 1):
            out += list(combinations_with_replacement(range(n), d))
        return tuple(out)

    @cached_property
    def _names(self) -> tuple[str, ...]:
        # format_term of each monomial, with each (regressor, power) factor formatted once
        base = self.base
        factor: dict[tuple[int, int], str] = {}
        names = []
        for mono in self._monomials:
            parts = []
            for i in dict.fromkeys(mono):  # sorted indices: equal ones are adjacent, first-appearance order
                key = (i, mono.count(i))
                if key not in factor:
                    factor[key] = format_term([base[i]] * key[1])
                parts.append(factor[key])
            names.append("*".join(parts) if parts else format_term([]))
        return tuple(names)

    def count(self) -> int:
        """Number of candidates, ``C(n_base + degree, degree)`` with the constant."""
        n = len(self.base)
        return comb(n + self.degree, self.degree) - (0 if self.constant else 1)

    def meta(self) -> dict:
        extra = {}
        if self.functions:
            extra = {
                FUNCTIONS_KEY: dict(self.functions),
                "function_lags": {f: list(lags) for (f, _), lags in zip(self.functions, self.function_lags, strict=True)},
            }
        return {
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "degree": self.degree,
            "input_lags": list(self.input_lags),
            "output_lags": list(self.output_lags),
            "constant": self.constant,
            "max_lag": self.max_lag,
            **extra,
        }


@dataclass(frozen=True)
class FunctionBasis:
    """Candidate functions (name -> formula, see plugins/narmax/basis/functions.py) and the lags they are taken at
    (None: an output-reading function the output lags, any other the input lags)."""

    formulas: Mapping[str, str] | None = None
    lags: int | Sequence[int] | None = None


def _check_count(n_inputs: int, input_lags: int | Sequence[int], outs: tuple[str, ...], output_lags: int | Sequence[int],
                 f_lags: tuple[tuple[int, ...], ...], degree: int, constant: bool, max_candidates: int | None) -> None:
    """Refuse settings that expand to more than ``max_candidates`` candidates, before anything is expanded."""
    n_base = len(outs) * _lag_count(output_lags, first=1) + n_inputs * _lag_count(input_lags, first=0)
    n_base += sum(len(lags) for lags in f_lags)
    count = comb(n_base + int(degree), int(degree)) - (0 if constant else 1)
    if max_candidates is not None and count > max_candidates:
        raise ValueError(
            f"{n_inputs} input(s) at input_lags={input_lags!r} and {len(outs)} output(s) at "
            f"output_lags={output_lags!r} give {n_base} base regressors, and degree {degree} gives "
            f"C({n_base} + {degree}, {degree}) = {count:,} candidate terms, more than "
            f"max_candidates={max_candidates:,}: lower the degree or the lags, or raise max_candidates"
        )


def _function_lags(
    fns: CandidateFunctions,
    outputs: tuple[str, ...],
    inputs: tuple[str, ...],
    input_lags: int | Sequence[int],
    output_lags: int | Sequence[int],
    function_lags: int | Sequence[int] | None,
) -> tuple[tuple[int, ...], ...]:
    """Each function's lags (see :meth:`CandidateSpec.build`); lag 0 of an output-reading one is refused."""
    out: list[tuple[int, ...]] = []
    for name in fns.names:
        reads_output = bool(fns.reads(name) & set(outputs))
        if function_lags is not None:
            lags = normalise_lags(function_lags, first=0, what="function_lags")
        elif reads_output:
            lags = normalise_lags(output_lags, first=1, what="output_lags")
        else:
            lags = normalise_lags(input_lags, first=0, what="input_lags")
        if reads_output and 0 in lags:
            raise ValueError(f"function {name!r} reads an output, so it cannot be a regressor at lag 0 "
                             f"(function_lags {list(lags)})")
        out.append(lags)
    return tuple(out)


@dataclass(frozen=True)
class RegressorMatrix:
    """The candidate matrix as a table, plus how many rows had missing values."""

    df: pl.DataFrame  # episode, k, one column per output, one per candidate
    candidates: list[str]
    n_dropped: int
    dropped_episodes: dict[str, int]  # episode (as text) -> rows dropped


_VARIABLE = re.compile(TERM_NAME)  # a name of the term grammar


def check_variable_names(names: Sequence[str]) -> None:
    """Every input and output must be a name of the term grammar, or its terms could not be read back.

    A column ``'my u'`` would give the term ``my u(k)``, which ``narmax.ope`` then failed to parse
    with a ValueError about the term. Raises ``ValueError`` naming the column.
    """
    for name in names:
        if not isinstance(name, str) or not _VARIABLE.fullmatch(name):
            raise ValueError(
                f"column {name!r} cannot be a variable of a model: names are letters, digits and '_', not "
                "starting with a digit (terms are written name(k-j)); rename the column (ingest.csv's `columns`)"
            )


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
        counted before dropping), the outputs, then the candidates (float64),
        rows in the input's order.

    The products are computed in numpy into one column-major block (each
    monomial left to right, so the values are those of the polars
    expression ``b0 * b1 * ...``), which is several times faster than one
    polars expression per candidate and lets ``narmax.ope`` view the block
    without a copy.
    """
    fns = spec.candidate_functions
    used = list(dict.fromkeys([*spec.outputs, *spec.inputs, *fns.arguments]))
    _check_columns(data, used, fns.names, source)
    ep_col, runs, order = _episode_runs(data, episode)
    k_all, rows = _steps_and_samples(runs, data.height, spec.max_lag)
    values = {c: data.get_column(c).cast(pl.Float64).to_numpy() for c in used}
    if order is not None:
        values = {c: v[order] for c, v in values.items()}
    values.update(fns.columns(values))
    B, T = _lagged(values, spec, rows)
    ok = np.isfinite(B).all(axis=1) & np.isfinite(T).all(axis=1)

    src = rows if order is None else order[rows]  # each sample's row in ``data``
    if order is not None:  # back to the input's row order
        back = np.argsort(src, kind="stable")
        src, rows, B, T, ok = src[back], rows[back], B[back], T[back], ok[back]
    dropped: dict[str, int] = {}
    if not ok.all():
        dropped = _dropped_per_episode(ep_col, src[~ok])
        src, rows, B, T = src[ok], rows[ok], B[ok], T[ok]

    out = pl.from_numpy(_products(B, T, spec), schema=[*spec.outputs, *spec.names])
    ep_out = ep_col.gather(src) if ep_col is not None else pl.Series(episode, np.zeros(src.size, dtype=np.int64))
    out.insert_column(0, pl.Series("k", k_all[rows], dtype=pl.Int64))
    out.insert_column(0, ep_out.alias(episode))
    return RegressorMatrix(out, spec.names, int(ok.size - ok.sum()), dropped)


def _steps_and_samples(runs: np.ndarray, n: int, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """k, each row's index within its episode, and the rows that are samples (all their lags inside the episode)."""
    starts = np.flatnonzero(np.diff(runs, prepend=-1)) if n else np.zeros(0, dtype=np.int64)
    k_all = np.arange(n, dtype=np.int64) - starts[runs] if n else np.zeros(0, dtype=np.int64)
    return k_all, np.flatnonzero(k_all >= max_lag)


def _check_columns(data: pl.DataFrame, used: Sequence[str], function_names: Sequence[str], source: str) -> None:
    """Every column the candidates read is present and numeric, and no function shadows a column."""
    shadowed = [f for f in function_names if f in data.columns]
    if shadowed:
        raise InputError(f"function name(s) {', '.join(shadowed)} are also columns of the table; rename them",
                         source=source)
    missing = [c for c in used if c not in data.columns]
    if missing:
        raise InputError(
            f"missing column(s) {', '.join(missing)}; the table has {', '.join(data.columns)}",
            source=source,
        )
    schema = data.schema
    for c in used:
        if not schema[c].is_numeric():
            raise InputError(f"column {c!r} must be numeric, got {schema[c]}", source=source)


def _episode_runs(data: pl.DataFrame, episode: str) -> tuple[pl.Series | None, np.ndarray, np.ndarray | None]:
    """The episode column (None: one episode), each row's run id, and the stable order grouping interleaved episodes.

    The order is None when every episode's rows are contiguous already (no reordering needed).
    """
    n = data.height
    if episode not in data.columns:
        return None, np.zeros(n, dtype=np.int64), None
    ep_col = data.get_column(episode)
    runs = ep_col.rle_id().to_numpy()
    if n and int(runs[-1]) + 1 != ep_col.n_unique():  # interleaved episodes: group rows stably
        order = data.select(pl.arg_sort_by(episode, maintain_order=True, nulls_last=True)).to_series().to_numpy()
        return ep_col, ep_col.gather(order).rle_id().to_numpy(), order
    return ep_col, runs, None


def _lagged(values: Mapping[str, np.ndarray], spec: CandidateSpec, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The lagged base factors ``B`` (samples x base) and the outputs ``T`` (samples x outputs) at ``rows``."""
    B = np.empty((rows.size, len(spec.base)), order="F")
    for i, (name, lag) in enumerate(spec.base):
        np.take(values[name], rows - lag, out=B[:, i])
    T = np.empty((rows.size, len(spec.outputs)), order="F")
    for i, y in enumerate(spec.outputs):
        np.take(values[y], rows, out=T[:, i])
    return B, T


def _dropped_per_episode(ep_col: pl.Series | None, bad_rows: np.ndarray) -> dict[str, int]:
    """Samples dropped for a missing value, counted per episode (in order of first appearance)."""
    bad = ep_col.gather(bad_rows) if ep_col is not None else pl.Series(np.zeros(bad_rows.size, dtype=np.int64))
    return {str(v): int(c) for v, c in pl.DataFrame({"e": bad}).group_by("e", maintain_order=True).len().iter_rows()}


def _products(B: np.ndarray, T: np.ndarray, spec: CandidateSpec) -> np.ndarray:
    """One column-major block: the outputs, then every candidate monomial's product of base factors."""
    n_y = len(spec.outputs)
    block = np.empty((B.shape[0], n_y + len(spec.names)), order="F")
    block[:, :n_y] = T
    for j, mono in enumerate(spec.monomials, start=n_y):
        col = block[:, j]
        if not mono:
            col.fill(1.0)
        elif len(mono) == 1:
            col[:] = B[:, mono[0]]
        else:
            np.multiply(B[:, mono[0]], B[:, mono[1]], out=col)
            for i in mono[2:]:
                col *= B[:, i]
    return block
