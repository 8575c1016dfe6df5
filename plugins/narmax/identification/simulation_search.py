"""Strategy ``free_run``: the one-step choice refined by the joint free-run (simulation) error.

One-step-ahead selection (FROLS/ERR) judges a term by how much it lowers the one-step
residual; on closed-loop or non-polynomial data it picks terms that predict one step well and
simulate badly (issue 12). This strategy re-selects by the *free-run error over the training
episodes* (``selection/free_run_scorer.py``), in the spirit of Piroddi and Spinelli (2003) and
Farina and Piroddi: from the one-step choice, adding and pruning terms so that it cannot end
below it (``selection/add_prune_search.py``, ``start: one_step``), or from each output's first
path term (``selection/greedy_search.py``, ``start: first_term``); optionally the coefficients
are refined on the simulation error (``refine``); it never returns a model that simulates worse
than the one-step choice. With ``folds > 1`` each structure is scored on every fold of episodes
with coefficients fitted on the others.

Exact: the least-squares coefficients of each structure, the free-run errors. Heuristic: the
searches explore a small part of the structures, and neither greedy pass is a global optimum.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from plugins.errors import InputError
from plugins.narmax.basis.functions import META_KEY
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.identification.one_step import one_step_selections
from plugins.narmax.identification.protocol import MapFn
from plugins.narmax.selection.add_prune_search import search_from
from plugins.narmax.selection.free_run_scorer import (
    FreeRunScorer,
    fold_factors,
    functions_meta,
    refine_coefficients,
    training_segments,
)
from plugins.narmax.selection.greedy_search import select_by_simulation
from plugins.narmax.simulation.prediction import set_max_lag
from plugins.narmax.types import CandidateTable, Chosen, FreeRunSearch, IdentSpec, Selection


def choose(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen:
    """The :class:`~plugins.narmax.identification.protocol.Strategy` of this module."""
    one_step = one_step_selections(data, spec, map_fn)
    selections, summary = simulation_selection(data, one_step, spec.strategy, chunk_rows=spec.chunk_rows,
                                               max_terms=spec.rules.max_terms)
    metrics = {"simulation.one_step_error": summary["one_step_error"],
               "simulation.free_run_error": summary["free_run_error"], "simulation.free_runs": summary["free_runs"]}
    return Chosen(selections, metrics=metrics)


def scorer(data: CandidateTable, outputs: list[str], folds: int, chunk_rows: int) -> FreeRunScorer:
    """The free-run scorer of ``outputs`` over the training episodes (with ``folds`` R factors), loop models checked."""
    df, meta, episode = data.df, data.meta, data.episode
    candidates = list(meta["candidates"])
    seg = training_segments(df, candidates, outputs, meta.get(META_KEY), episode)
    columns = [*candidates, *outputs]
    R = r_factor(df, columns, chunk_rows)
    search = FreeRunScorer(R, candidates, outputs, df.height, seg, functions_meta(meta), loop=dict(data.loop or {}))
    clash = sorted(set(search.loop) & set(outputs))
    if clash:
        raise InputError(f"loop models predict {clash}, which this stage identifies", source="loop")
    unknown = sorted({v for m in search.loop.values() for v, _ in m.regressors} - set(seg.data))
    if unknown:
        raise InputError(f"loop models read {unknown}, which the regressor table does not provide", source="loop")
    if folds > 1:
        search.fold_R, search.fold_of = fold_factors(df, columns, seg, folds, episode, chunk_rows)
    return search


def simulation_selection(
    data: CandidateTable, selections: Sequence[Selection], how: FreeRunSearch, *, chunk_rows: int = 50_000,
    max_terms: int = 30,
) -> tuple[list[Selection], dict]:
    """Re-select one-step ``selections`` (one per output, a coupled set) by the joint free-run error.

    Returns the new selections (``chosen_from = "free_run"``, coefficients by least
    squares or refined) and a summary: the errors of the one-step and the chosen
    structures, the number of free runs, and the search's log.
    """
    search = scorer(data, [s.output for s in selections], how.folds, chunk_rows)
    min_improvement = how.min_improvement
    paths = {s.output: [r["term"] for r in s.path if r["pass"] == "forward"] or list(s.terms) for s in selections}
    one_step_error = search.score({s.output: list(s.terms) for s in selections}) if all(s.terms for s in selections) else np.inf
    warnings: list[str] = []
    if how.start == "one_step" and np.isfinite(one_step_error):
        found = search_from(search, {s.output: list(s.terms) for s in selections}, paths,
                            max(set_max_lag(search.fit(paths)), 0), min_improvement=min_improvement,
                            max_terms=max_terms)
        terms, warnings = found.terms, found.warnings
        best = search.score(terms)
    else:
        terms, best = select_by_simulation(search, paths, max_terms=max_terms, min_improvement=min_improvement)
    if not best <= one_step_error and np.isfinite(one_step_error):  # never return worse than the one-step choice
        warnings.append(f"the simulation-error search ended worse than the one-step choice ({best:.4g} > "
                        f"{one_step_error:.4g} joint free-run error); returning the one-step model")
        terms, best = {s.output: list(s.terms) for s in selections}, one_step_error
    models = search.fit(terms)
    refined = False
    if how.refine:
        better = refine_coefficients(search, models)
        refined = better is not models and any(better[o] is not models[o] for o in models)
        models, best = better, search.error(better)
    fits = search.least_squares(terms)
    out = []
    for s in selections:
        m, ls = models[s.output], fits[s.output]
        err_of = {r["term"]: r["err"] for r in s.path if r["pass"] == "forward"}
        out.append(replace(
            s, terms=list(m.terms), coefficients=m.coefficients,
            std_errors=np.full(len(m.terms), np.nan) if refined else ls.std_errors,  # no LS errors for refined ones
            rss=ls.rss, sigma2=ls.sigma2, criterion_value=None,
            err=np.array([err_of.get(t, np.nan) for t in m.terms]), chosen_from="free_run",
            warnings=[*s.warnings, *warnings],
        ))
    summary = {"one_step_error": one_step_error, "free_run_error": best, "free_runs": search.evaluations,
               "refined": refined, "log": search.log}
    return out, summary
