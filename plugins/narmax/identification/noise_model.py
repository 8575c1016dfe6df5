"""Strategy ``noise_model`` (NARMAX): process and noise terms selected together, then guarded.

:func:`identify_with_noise` alternates selection (``selection/select.py``) with extended least
squares (``estimation/extended_least_squares.py``: the noise columns, the residual recursion and
the loop of one output, which gets the selection as a function). :func:`guard_noise_models`
applies the two rules of ``estimation/noise_guard.py``: an invertible moving average, and a
process part that simulates no worse than the NARX model of the same data
(:func:`no_worse_than_narx`, saturated free-run errors of ``selection/held_out.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from plugins.errors import InputError
from plugins.narmax.estimation.columns import dense_columns
from plugins.narmax.estimation.extended_least_squares import (
    NoiseColumns,
    base_factors,
    els_iterations,
    extend_r,
    noise_candidates,
)
from plugins.narmax.estimation.noise_guard import invertible
from plugins.narmax.identification.protocol import MapFn
from plugins.narmax.selection.free_run_scorer import (
    FreeRunScorer,
    functions_meta,
    training_segments,
)
from plugins.narmax.selection.held_out import candidate_lag, fold_errors
from plugins.narmax.selection.outputs import choose_algorithm, select_from_table
from plugins.narmax.selection.select import select_model
from plugins.narmax.terms import is_noise, parse_term
from plugins.narmax.types import (
    CandidateTable,
    Chosen,
    IdentSpec,
    NoiseFit,
    NoiseSettings,
    Rules,
    Selection,
)


def identify_with_noise(
    data: CandidateTable,
    noise: NoiseSettings,
    rules: Rules,
    *,
    algorithm: str = "auto",
    chunk_rows: int = 50_000,
    selector: Callable[..., Selection] = select_model,
) -> list[tuple[Selection, NoiseFit]]:
    """Identify one NARMAX model per output: process and noise terms selected together.

    ``data.df`` is a ``narmax.regressors`` table (columns ``episode``, ``k``, the
    outputs, the candidates), in memory; ``rules`` are the selections' stopping and pruning rules;
    ``selector`` the selection (``select_model``'s signature; or iOFR, the structure mode's).
    Each output starts from its NARX model, selected the same way.

    The candidate matrix is held in memory (the residuals and noise columns
    are full-length series anyway). ``tsqr`` factors ``[X Y] = Q R`` once;
    each selection then extends ``R`` by the noise columns (``Q^T Z`` and a QR
    of the part of ``Z`` outside ``Q``, orthogonalised twice), so an iteration
    costs ``O(N M n_z)``, not another ``O(N M^2)`` QR. ``direct`` runs on
    ``[X Z]`` itself. ``auto`` chooses as :func:`~plugins.narmax.selection.outputs.choose_algorithm`
    does for the augmented size.
    """
    df, candidates, outputs, episode = data.df, data.candidates, list(data.outputs), data.episode
    if df.height == 0:
        raise InputError("the regressor table has no rows", source="regressor table")
    if "k" not in df.columns:
        raise InputError(
            "noise models need the step column 'k' (narmax.regressors writes it) to lag the residuals "
            "within episodes", source="regressor table",
        )
    noise_names = noise_candidates(base_factors(candidates), noise.lags, noise.degree)
    ep = df[episode].to_numpy() if episode in df.columns else np.zeros(df.height, dtype=np.int64)
    columns = NoiseColumns(df, noise_names, ep)
    X, norms2 = dense_columns(df, candidates)
    Y, _ = dense_columns(df, outputs)
    n, m = X.shape
    used = choose_algorithm(n, m + len(noise_names), len(outputs), rules, algorithm=algorithm,
                            chunk_rows=max(chunk_rows, n))
    Q, R = np.linalg.qr(np.hstack([X, Y])) if used == "tsqr" else (None, None)

    def select(j: int, Z: np.ndarray | None) -> Selection:
        names = candidates if Z is None else [*candidates, *noise_names]
        if used == "direct":
            A = X if Z is None else np.hstack([X, Z])
            n2 = norms2 if Z is None else np.concatenate([norms2, np.einsum("ij,ij->j", Z, Z)])
            sel = selector(A, Y[:, j], names, n, output=outputs[j], rules=rules, norms2=n2)
        else:
            F = R if Z is None else extend_r(Q, R, Z)
            cols = [*range(m), *range(m + len(outputs), F.shape[1])]
            sel = selector(F[:, cols], F[:, m + j], names, n, output=outputs[j], rules=rules)
        return replace(sel, algorithm=used)

    results = []
    for j in range(len(outputs)):
        results.append(els_iterations(select(j, None), Y[:, j], X, candidates, columns, lambda Z, j=j: select(j, Z), noise))
    return results



def no_worse_than_narx(search: FreeRunScorer, narx: Sequence[Selection], narmax: Sequence[Selection], lag: int
                       ) -> tuple[list[Selection], dict[str, str]]:
    """Rule 2: per output, the NARX selection when the NARMAX process part simulates worse over ``search``'s segments."""
    out, warnings = [], {}
    for a, b in zip(narx, narmax, strict=True):
        proc = [i for i, t in enumerate(b.terms) if not is_noise(parse_term(t))]
        if not proc or not a.terms:
            out.append(b)
            continue
        terms = [{a.output: list(a.terms)}, {b.output: [b.terms[i] for i in proc]}]
        coefs = [{a.output: np.asarray(a.coefficients)[None, :]}, {b.output: np.asarray(b.coefficients)[proc][None, :]}]
        one = replace(search, outputs=[a.output])  # the other outputs are read from the data
        scores = fold_errors(one, terms, lag, coefficients=coefs)
        if scores.pooled[1] > scores.pooled[0]:
            warnings[b.output] = (f"output {b.output!r}: the NARMAX model's process part simulates worse than the NARX model "
                                  f"of the same data (free-run error {scores.pooled[1]:.4g} against {scores.pooled[0]:.4g}); "
                                  "returning the NARX model")
            out.append(replace(a, warnings=[*a.warnings, *b.warnings]))
        else:
            out.append(b)
    return out, warnings


def guard_noise_models(data: CandidateTable, narmax: Sequence[Selection], spec: IdentSpec) -> list[Selection]:
    """Both rules of ``estimation/noise_guard.py`` for the NARMAX selections (warnings go into them)."""
    candidates, outputs, df = data.candidates, [s.output for s in narmax], data.df
    repaired = []
    for s in narmax:
        fixed, warning = invertible(s)
        repaired.append(replace(fixed, warnings=[*fixed.warnings, warning]) if warning else fixed)
    narx = select_from_table(df, candidates, outputs, spec.rules, chunk_rows=spec.chunk_rows, algorithm=spec.algorithm)
    seg = training_segments(df, candidates, outputs, data.meta.get("functions"), data.episode)
    search = FreeRunScorer(np.zeros((0, len(candidates) + len(outputs))), candidates, outputs, df.height, seg,
                           functions_meta(data.meta))  # no R factor: every model is scored with its own coefficients
    chosen, warnings = no_worse_than_narx(search, narx, repaired, candidate_lag(candidates))
    return [replace(s, warnings=[*s.warnings, warnings[s.output]]) if s.output in warnings else s for s in chosen]


def noise_selections(data: CandidateTable, spec: IdentSpec, noise: NoiseSettings,
                     selector: Callable[..., Selection] = select_model) -> list[tuple[Selection, NoiseFit]]:
    """Every output's NARMAX selection with ``noise``, by ``spec``'s rules (or ``selector``), before the guard."""
    return identify_with_noise(data, noise, spec.rules, algorithm=spec.algorithm, chunk_rows=spec.chunk_rows,
                               selector=selector)


def choose(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen:
    """The :class:`~plugins.narmax.identification.protocol.Strategy` of this module (the noise model runs in memory)."""
    noise = spec.strategy.noise
    found = noise_selections(data, spec, noise)
    selections = guard_noise_models(data, [s for s, _ in found], spec)
    fits = {s.output: f for s, f in found}  # noise meta only where the noise model was kept
    fits = {s.output: fits[s.output] for s in selections if any(is_noise(parse_term(t)) for t in s.terms)}
    return Chosen(selections, fits, noise=noise)
