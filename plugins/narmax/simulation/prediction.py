"""One-step-ahead prediction and free-run simulation of a set of (possibly coupled) models.

A *model set* maps each output to its :class:`~plugins.narmax.model.Model`. Outputs may
feed each other: the paper's perception models (Table 5) predict ``d(k)``, ``alpha(k)``
and ``beta(k)`` from ``d(k-1)``, ``alpha(k-1)``, ``beta(k-1)`` and the commands
``v(k-1)``, ``omega(k-1)``; adding the controller models of ``v`` and ``omega`` closes
the loop. Every variable a model reads that no model of the set predicts is an *input*,
taken from the data.

- **One-step-ahead**: every regressor is taken from the data, so the prediction at k
  uses the real past. Residuals of this prediction are what the correlation tests judge.
- **Free run**: the outputs are fed back. Each segment (an episode, or a piece of one
  cut at missing data) starts from the real data for its first ``L`` samples, where
  ``L`` is the largest lag of the set; from ``k = L`` on, every output regressor is the
  model's own earlier prediction, and only the inputs come from the data. Outputs read
  at lag 0 by other models are computed first (the set's evaluation order); a lag-0
  cycle (an algebraic loop) is rejected.

Data layout (:class:`Segments`): each variable is a NaN-padded array of shape
``(T, n_segments)``, segments aligned at their first sample, so step k of the free run
is one row for all segments at once (vectorised across episodes).

Speed: the free run is sequential in k, so its cost is the per-step overhead. The model
set is compiled once into a Python function that runs the whole loop with the
coefficients as literals and every lagged value read once per step
(:func:`compile_free_run`). With one segment the loop runs on Python floats (about 0.3
microseconds per term and step, no numpy call per step); with many segments on rows of
the padded arrays. ``method="evaluate"`` is the plain reference: it calls
:meth:`Model.evaluate` for every step, and the tests check that both agree.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from graphlib import CycleError, TopologicalSorter
from typing import Any, Literal

import numpy as np
import polars as pl

from plugins.narmax.basis.functions import CandidateFunctions
from plugins.narmax.model import Model

#: Above this many segments the compiled free run steps all segments at once with numpy;
#: at or below it, it loops over segments on Python floats (measured: bench_free_run.py).
VECTORISE_ABOVE = 16


@dataclass(frozen=True)
class Segments:
    """Contiguous, gap-free pieces of episodes as NaN-padded arrays aligned at their start.

    Attributes
    ----------
    data : dict of str to numpy.ndarray, each shape (T, n)
        Every variable; ``data[v][j, s]`` is sample j of segment s, NaN beyond its length.
    lengths : numpy.ndarray of int, shape (n,)
        Samples per segment.
    episode : list, length n
        The episode each segment belongs to.
    k0 : numpy.ndarray of int, shape (n,)
        Position in its episode (0-based row count) of each segment's first sample, so
        sample j of segment s is ``k = k0[s] + j`` of its episode.
    """

    data: dict[str, np.ndarray]
    lengths: np.ndarray
    episode: list
    k0: np.ndarray

    @property
    def n(self) -> int:
        return int(self.lengths.size)

    @property
    def horizon(self) -> int:
        return int(self.lengths.max()) if self.lengths.size else 0

    def valid(self) -> np.ndarray:
        """Mask of shape (T, n): True where a segment has a sample."""
        return np.arange(self.horizon)[:, None] < self.lengths[None, :]

    def select(self, index: Sequence[int] | np.ndarray) -> Segments:
        """The segments at ``index`` (re-padded to their own longest length)."""
        index = np.asarray(index, dtype=np.int64)
        lengths = self.lengths[index]
        t = int(lengths.max()) if lengths.size else 0
        return Segments(
            {v: a[:t, index] for v, a in self.data.items()},
            lengths,
            [self.episode[i] for i in index],
            self.k0[index],
        )

    @classmethod
    def from_arrays(cls, series: Sequence[Mapping[str, np.ndarray]], episodes: Sequence[Any] | None = None) -> Segments:
        """Segments from one mapping ``variable -> 1-D array`` per segment (all gap-free)."""
        names = list(series[0]) if series else []
        lengths = np.array([len(np.asarray(s[names[0]])) for s in series], dtype=np.int64) if names else np.zeros(0, np.int64)
        t = int(lengths.max()) if lengths.size else 0
        data = {v: np.full((t, len(series)), np.nan) for v in names}
        for s, item in enumerate(series):
            for v in names:
                data[v][: lengths[s], s] = np.asarray(item[v], dtype=np.float64)
        eps = list(episodes) if episodes is not None else list(range(len(series)))
        return cls(data, lengths, eps, np.zeros(len(series), dtype=np.int64))


def segments_from_frame(
    df: pl.DataFrame, columns: Sequence[str], episode: str | None = "episode", position: str | None = None
) -> tuple[Segments, int]:
    """Cut a table into gap-free segments of its episodes.

    Parameters
    ----------
    df : polars.DataFrame
        Rows in time order within each episode (episodes may be interleaved; they are
        taken in order of first appearance).
    columns : sequence of str
        The numeric columns to keep. A row with a null or NaN in any of them is a gap:
        it is dropped and its episode is split there, because no lag may reach across
        a missing sample.
    episode : str or None
        The episode column; None treats the whole table as one episode, numbered 0.
    position : str, optional
        An integer column holding each row's step k in its episode (for rows selected
        out of a longer table). A jump in it splits the segment like a gap does.
        Default: the row count within the episode.

    Returns
    -------
    (Segments, int)
        The segments, and the number of rows dropped as gaps.
    """
    n_rows = df.height
    codes, labels = _episode_codes(df, episode)
    order = np.argsort(codes, kind="stable")
    codes = codes[order]
    values = {c: df.get_column(c).cast(pl.Float64).fill_null(np.nan).to_numpy()[order] for c in columns}
    ok = np.ones(n_rows, dtype=bool)
    for a in values.values():
        ok &= ~np.isnan(a)
    first_of_episode = np.r_[True, codes[1:] != codes[:-1]] if n_rows else np.zeros(0, bool)
    k, jump = _steps_in_episode(df, position, order, first_of_episode)
    # a segment starts at a valid row whose predecessor is invalid, not the step before,
    # or in another episode
    prev_ok = np.r_[False, ok[:-1]] if n_rows else ok
    seg_start = ok & (first_of_episode | ~prev_ok | jump)
    seg_id = np.cumsum(seg_start) - 1
    rows = np.flatnonzero(ok)
    sid = seg_id[rows]
    n_seg = int(seg_start.sum())
    seg_first = np.flatnonzero(seg_start)
    pos = k[rows] - k[seg_first][sid]
    lengths = np.bincount(sid, minlength=n_seg).astype(np.int64)
    t = int(lengths.max()) if n_seg else 0
    data: dict[str, np.ndarray] = {}
    for c, a in values.items():
        padded = np.full((t, n_seg), np.nan)
        padded[pos, sid] = a[rows]
        data[c] = padded
    eps = [labels[c] for c in codes[seg_first]]
    return Segments(data, lengths, eps, k[seg_first].astype(np.int64)), int(n_rows - ok.sum())


def _episode_codes(df: pl.DataFrame, episode: str | None) -> tuple[np.ndarray, list]:
    """Each row's episode as an integer code (order of first appearance), and the episode labels."""
    if episode is None:
        return np.zeros(df.height, dtype=np.int64), [0]
    ep = df.get_column(episode)
    labels = ep.unique(maintain_order=True).to_list()
    return ep.replace_strict(labels, list(range(len(labels))), return_dtype=pl.Int64).to_numpy(), labels


def _steps_in_episode(
    df: pl.DataFrame, position: str | None, order: np.ndarray, first_of_episode: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each sorted row's step k in its episode, and where k jumps (a row selected out of a longer table)."""
    n_rows = df.height
    if position is None:
        starts = np.flatnonzero(first_of_episode)
        counts = np.diff(np.r_[starts, n_rows])
        return np.arange(n_rows) - np.repeat(starts, counts), np.zeros(n_rows, dtype=bool)
    k = df.get_column(position).cast(pl.Int64).to_numpy()[order]
    return k, (np.r_[False, np.diff(k) != 1] if n_rows else np.zeros(0, bool))


# --------------------------------------------------------------------------- model sets


def set_max_lag(models: Mapping[str, Model]) -> int:
    """The largest lag of any model of the set: the free run's warm-up length L."""
    return max((m.max_lag for m in models.values()), default=0)


def evaluation_order(models: Mapping[str, Model]) -> list[str]:
    """The outputs in an order where every output read at lag 0 is computed before its reader.

    Raises
    ------
    ValueError
        When a model reads its own output at lag 0, or lag-0 reads form a cycle
        (an algebraic loop the free run cannot step).
    """
    graph: dict[str, set[str]] = {}
    for out, m in models.items():
        if m.output != out:
            raise ValueError(f"model set key {out!r} holds the model of {m.output!r}")
        now = {name for name, lag in m.regressors if lag == 0 and name in models}
        if out in now:
            raise ValueError(f"model {out!r} reads {out}(k), its own current output; it cannot be simulated")
        graph[out] = now
    try:
        return list(TopologicalSorter(graph).static_order())
    except CycleError as exc:
        cycle = " -> ".join(exc.args[1])
        raise ValueError(f"the models read each other at lag 0 in a loop ({cycle}): an algebraic loop") from None


def variables(models: Mapping[str, Model]) -> list[str]:
    """Every variable the set reads or predicts: outputs first, then inputs, in order of use.

    Candidate functions (``meta["functions"]``, :mod:`plugins.narmax.basis.functions`) count
    as variables, and so do the columns their formulas read.
    """
    seen = dict.fromkeys(models)
    for m in models.values():
        for name, _ in m.regressors:
            seen.setdefault(name, None)
    for a in set_functions(models).arguments:
        seen.setdefault(a, None)
    return list(seen)


def set_functions(models: Mapping[str, Model]) -> CandidateFunctions:
    """The candidate functions the set's models read (from their metadata)."""
    return CandidateFunctions.from_models(models.values())


def data_variables(models: Mapping[str, Model]) -> list[str]:
    """The columns the data must provide: :func:`variables` without the functions (computed)."""
    fns = set_functions(models)
    return [v for v in variables(models) if v not in fns.exprs]


def inputs_of(models: Mapping[str, Model]) -> list[str]:
    """The variables the set reads but does not predict."""
    return [v for v in variables(models) if v not in models]


def with_functions(models: Mapping[str, Model], seg: Segments) -> Segments:
    """``seg`` with every function column of the set computed from its arguments' columns."""
    fns = set_functions(models)
    if not fns:
        return seg
    missing = [a for a in fns.arguments if a not in seg.data]
    if missing:
        raise KeyError(f"the candidate functions need column(s) {', '.join(missing)}")
    return Segments({**seg.data, **fns.columns(seg.data)}, seg.lengths, seg.episode, seg.k0)


# --------------------------------------------------------------------------- one step


def one_step(models: Mapping[str, Model], seg: Segments, warmup: int | None = None) -> dict[str, np.ndarray]:
    """One-step-ahead predictions: each model evaluated on the real regressor values.

    Parameters
    ----------
    models : mapping of str to Model
    seg : Segments
        Must hold every variable of :func:`variables`.
    warmup : int, optional
        First predicted sample of each segment; defaults to :func:`set_max_lag`, so
        one-step and free-run predictions cover the same samples.

    Returns
    -------
    dict of str to numpy.ndarray, each shape (T, n)
        Predictions per output, NaN for the first ``warmup`` samples and beyond each
        segment's end.
    """
    lag = set_max_lag(models) if warmup is None else warmup
    seg = with_functions(models, seg)
    t = seg.horizon
    valid = seg.valid()
    out: dict[str, np.ndarray] = {}
    for name, m in models.items():
        pred = np.full((t, seg.n), np.nan)
        if t > lag:
            values = {(v, j): seg.data[v][lag - j : t - j] for v, j in m.regressors}
            with np.errstate(all="ignore"):
                pred[lag:] = np.broadcast_to(m.evaluate(values), (t - lag, seg.n))
        pred[~valid] = np.nan
        out[name] = pred
    return out


# --------------------------------------------------------------------------- free run


def compile_free_run(models: Mapping[str, Model], symbolic: bool = False) -> Any:
    """Compile a model set into one function running the whole free-run loop.

    With ``symbolic=True`` the coefficients are not literals but read from a fourth
    argument, ``run(buffers, start, stop, coefs)`` with ``coefs[out][t]`` the
    coefficient (a number, or an array broadcasting against the buffers' rows) of term
    ``t`` of ``out``: many coefficient sets of one structure then simulate in one loop
    (:mod:`plugins.narmax.selection.free_run_scorer` runs candidate structures side by side this way).

    The generated function ``run(buffers, start, stop)`` takes one buffer per variable of
    :func:`variables` (a list of floats or a 2-D array indexed by step; output buffers
    hold the real values before ``start``), and for k in ``range(start, stop)`` computes
    every output in :func:`evaluation_order` and stores it in its buffer. Each lagged
    value is read once per step; coefficients are exact float literals; the code is
    generated from the parsed factors (``Model.factors``), never from user text.
    Candidate functions that read an output are recomputed at the end of each step from
    the values just simulated (their source built from the parsed formula).
    """
    order = evaluation_order(models)
    names = variables(models)
    fns = set_functions(models)
    index = {v: i for i, v in enumerate(names)}
    loads: dict[tuple[str, int], str] = {}
    for m in models.values():
        for v, lag in m.regressors:
            if lag == 0 and v in models:
                continue  # the value computed earlier in this step
            loads.setdefault((v, lag), f"x{index[v]}_{lag}")

    def ref(v: str, lag: int) -> str:
        return f"o{index[v]}" if lag == 0 and v in models else loads[(v, lag)]

    body: list[str] = []
    for (v, lag), local in loads.items():
        body.append(f"{local} = b{index[v]}[k]" if lag == 0 else f"{local} = b{index[v]}[k - {lag}]")
    for out in order:
        m = models[out]
        terms: list[str] = []
        for t, (term, c) in enumerate(zip(m.factors, m.coefficients, strict=True)):
            pieces = [f"c{index[out]}[{t}]" if symbolic else repr(float(c))]
            for f in term:
                x = ref(f.name, f.lag)
                # repeated products, never **: a Python float ** raises OverflowError on divergence
                pieces.extend([x] * f.power)
            terms.append("(" + "*".join(pieces) + ")")
        i = index[out]
        body.append(f"o{i} = " + (" + ".join(terms) if terms else "0.0"))
        body.append(f"b{i}[k] = o{i}")
    scope: dict[str, Any] = {"inf": math.inf, "nan": math.nan}
    for f in fns.depending_on(models):
        src, needs = fns.source(f, lambda a: f"b{index[a]}[k]")
        scope.update(needs)
        body.append(f"b{index[f]}[k] = {src}")
    return _define_run(body, len(names), [index[out] for out in order] if symbolic else None, order, scope)


def _define_run(body: list[str], n_buffers: int, coef_index: list[int] | None, order: list[str], scope: dict[str, Any]) -> Any:
    """``run(buffers, start, stop, coefs=None)`` executing ``body`` for every step k (coefficients read from
    ``coefs`` when ``coef_index`` gives each output's buffer index)."""
    lines = ["def run(buffers, start, stop, coefs=None):"]
    lines += [f"    b{i} = buffers[{i}]" for i in range(n_buffers)]
    if coef_index is not None:
        lines += [f"    c{i} = coefs[{out!r}]" for i, out in zip(coef_index, order, strict=True)]
    lines.append("    for k in range(start, stop):")
    lines += [f"        {line}" for line in body]
    exec("\n".join(lines), scope)  # generated from parsed factors and float reprs only
    return scope["run"]


def _initial_buffers(seg: Segments, names: list[str], simulated: set[str], lag: int) -> list[np.ndarray]:
    """One buffer per variable: the data, with the simulated variables' values after the reset blanked (copies)."""
    buffers: list[np.ndarray] = []
    for v in names:
        a = seg.data[v]
        if v in simulated:
            a = a.copy()
            a[lag:] = np.nan  # an output is never read from the data after the reset
        buffers.append(a)
    return buffers


def _free_run_compiled(
    models: Mapping[str, Model], seg: Segments, buffers: list[np.ndarray], simulated: list[bool], lag: int, vectorise: bool
) -> None:
    """Run :func:`compile_free_run`'s loop into ``buffers``: on numpy rows (``vectorise``) or segment by segment
    on Python floats, copying the simulated variables back."""
    run = compile_free_run(models)
    if vectorise:
        run(buffers, lag, seg.horizon)
    else:
        for s in range(seg.n):
            length = int(seg.lengths[s])
            cols = [b[:length, s].tolist() for b in buffers]
            run(cols, lag, length)
            for i, sim in enumerate(simulated):
                if sim:
                    buffers[i][:length, s] = cols[i]


def free_run(
    models: Mapping[str, Model],
    seg: Segments,
    *,
    method: Literal["compiled", "evaluate"] = "compiled",
    vectorise: bool | None = None,
) -> dict[str, np.ndarray]:
    """Free-run simulation of a model set over every segment.

    Parameters
    ----------
    models : mapping of str to Model
        The set; outputs may feed each other (see the module docstring).
    seg : Segments
        Must hold every variable of :func:`variables`; the outputs' columns give the
        initial conditions (the first L samples of each segment) and nothing else.
    method : {"compiled", "evaluate"}
        ``compiled`` runs :func:`compile_free_run`; ``evaluate`` steps with
        :meth:`Model.evaluate`, the slow reference.
    vectorise : bool, optional
        Step all segments at once on numpy rows (True) or loop over segments on Python
        floats (False). Default: vectorise above :data:`VECTORISE_ABOVE` segments.
        ``method="evaluate"`` always vectorises.

    Returns
    -------
    dict of str to numpy.ndarray, each shape (T, n)
        Simulated outputs: the real values for the first L samples of each segment
        (the reset), then the simulation; NaN beyond each segment's end. A diverging
        simulation gives inf or NaN, without warnings.
    """
    models = {o: m.process() for o, m in models.items()}  # NARMAX noise terms have no part in a free run
    lag = set_max_lag(models)
    order = evaluation_order(models)
    names = variables(models)
    seg = with_functions(models, seg)
    derived = set(set_functions(models).depending_on(models))  # recomputed from simulated outputs
    t, n = seg.horizon, seg.n
    valid = seg.valid()
    if vectorise is None:
        vectorise = n > VECTORISE_ABOVE
    buffers = _initial_buffers(seg, names, set(models) | derived, lag)
    with np.errstate(all="ignore"):
        if method == "evaluate":
            _free_run_evaluate(models, order, names, buffers, lag, t)
        elif method == "compiled":
            _free_run_compiled(models, seg, buffers, [v in models or v in derived for v in names], lag, vectorise)
        else:
            raise ValueError(f"method must be 'compiled' or 'evaluate'. Got {method!r}")
    out: dict[str, np.ndarray] = {}
    for i, v in enumerate(names):
        if v in models:
            b = buffers[i]
            b[~valid] = np.nan
            out[v] = b
    return {v: out[v] for v in models}


def _free_run_evaluate(
    models: Mapping[str, Model], order: list[str], names: list[str], buffers: list[np.ndarray], lag: int, t: int
) -> None:
    index = {v: i for i, v in enumerate(names)}
    fns = set_functions(models)
    derived = fns.depending_on(models)
    for k in range(lag, t):
        for out in order:
            m = models[out]
            values = {(v, j): buffers[index[v]][k - j] for v, j in m.regressors}
            buffers[index[out]][k] = m.evaluate(values)
        for f, value in fns.columns({a: buffers[index[a]][k] for a in fns.arguments}, derived).items():
            buffers[index[f]][k] = value


# --------------------------------------------------------------------------- k steps ahead


def k_step(models: Mapping[str, Model], seg: Segments, k: int, warmup: int | None = None) -> dict[str, np.ndarray]:
    """k-step-ahead predictions: each sample predicted by a free run started ``k`` steps before it.

    The prediction of sample ``j`` of a segment resets the outputs from the real data at
    samples ``j - k - L + 1 .. j - k`` (``L`` the set's largest lag) and runs the models
    free for ``k`` steps with the real inputs; samples fewer than ``k`` steps after the
    segment's warm-up get the free run from the segment start (so ``k = 1`` is the
    one-step prediction and a ``k`` beyond every segment's length the free run). All
    windows are stepped at once, as columns of one vectorised free run.

    Returns
    -------
    dict of str to numpy.ndarray, each shape (T, n)
        Like :func:`free_run`: NaN for the first ``L`` samples and beyond each segment's end.
    """
    if k < 1:
        raise ValueError(f"k must be >= 1. Got {k}")
    lag = set_max_lag(models) if warmup is None else warmup
    t, n = seg.horizon, seg.n
    out = {o: np.full((t, n), np.nan) for o in models}
    mask = seg.valid()
    mask[: min(lag, t)] = False
    js, ss = np.nonzero(mask)
    if not js.size:
        return out
    first = np.maximum(0, js - lag - k + 1)
    lengths = js - first + 1
    width = int(lengths.max())
    rows = first[None, :] + np.arange(width)[:, None]
    inside = np.arange(width)[:, None] < lengths[None, :]
    cols = np.broadcast_to(ss[None, :], rows.shape)
    data = {}
    for v, a in seg.data.items():
        w = np.full((width, js.size), np.nan)
        w[inside] = a[rows[inside], cols[inside]]
        data[v] = w
    windows = Segments(data, lengths, [seg.episode[s] for s in ss.tolist()], seg.k0[ss] + first)
    sim = free_run(models, windows, vectorise=True)
    last = np.arange(js.size)
    for o in models:
        out[o][js, ss] = sim[o][lengths - 1, last]
    return out
