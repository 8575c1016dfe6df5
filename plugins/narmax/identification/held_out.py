"""Strategy ``held_out``: the candidate model that simulates best on data held out from its fit.

What a practitioner does by hand (issue 21): fit on part of the data, simulate the rest, keep
the model that simulates best. The candidates come from generators (``selection/choice.py``:
every size along the one-step path, backward elimination, the NARMAX selection's process
terms, the add/prune simulation search, coefficients refined on the simulation error); the
folds and the saturated held-out scores are ``selection/held_out.py``'s; the choice is the
one-standard-error rule of ``choice.pick``. With a noise model asked for, its guarded
selections are the noise generator's and the NARX path the others'; without one, the noise
generator is a linear moving average of ``generator_noise``'s lags.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from plugins.narmax.identification.noise_model import guard_noise_models, noise_selections
from plugins.narmax.identification.one_step import one_step_selections
from plugins.narmax.identification.protocol import MapFn
from plugins.narmax.selection.choice import choose as choose_candidate
from plugins.narmax.selection.free_run_scorer import training_segments
from plugins.narmax.selection.held_out import candidate_lag, held_out_search
from plugins.narmax.selection.outputs import select_from_table
from plugins.narmax.terms import is_noise, parse_term
from plugins.narmax.types import CandidateTable, Chosen, HeldOut, IdentSpec, Selection

#: The summary's entries kept in the model table's metadata (as ``held_out_<name>``).
META_KEYS = ("generator", "n_terms", "held_out_error", "holdout", "folds", "fold_ranges")


def choose(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen:
    """The :class:`~plugins.narmax.identification.protocol.Strategy` of this module."""
    how: HeldOut = spec.strategy
    noise_sel = None
    if how.noise is not None:  # that noise model's guarded selections; the candidates are the NARX path's
        guarded = guard_noise_models(data, [s for s, _ in noise_selections(data, spec, how.noise)], spec)
        noise_sel = guarded if "noise" in how.generators else None
        selections = select_from_table(data.df, data.candidates, list(data.outputs), spec.rules,
                                       chunk_rows=spec.chunk_rows, algorithm=spec.algorithm)
    else:
        selections = one_step_selections(data, spec, map_fn)
        if "noise" in how.generators:
            noise_sel = [s for s, _ in noise_selections(data, spec, how.generator_noise)]
    chosen, summary = held_out_selection(data, selections, how, noise_selections=noise_sel,
                                         chunk_rows=spec.chunk_rows, max_terms=spec.rules.max_terms)
    metrics = {"held_out.generator": summary["generator"], "held_out.n_terms": summary["n_terms"],
               "held_out.error": summary["held_out_error"], "held_out.free_runs": summary["free_runs"]}
    record_candidates(chosen, summary["candidates"])
    extra = {"selection": "held_out", **{f"held_out_{k}": summary[k] for k in META_KEYS}}
    return Chosen(chosen, extra=extra, metrics=metrics)


def record_candidates(chosen: list, candidates: list[dict]) -> None:
    """Append the scored candidates to each chosen selection's path (pass ``held_out:<generator>``)."""
    for s in chosen:
        s.path.extend({"output": s.output, "pass": f"held_out:{c['generator']}", "step": i + 1,
                       "n_terms": c["n_terms"], "term": c["terms"], "err": None, "cumulative_err": None,
                       "rss": None, "selected": c["selected"], "held_out_error": c["held_out_error"]}
                      for i, c in enumerate(candidates))


def held_out_selection(
    data: CandidateTable, selections: Sequence[Selection], how: HeldOut, *,
    noise_selections: Sequence[Selection] | None = None, chunk_rows: int = 50_000, max_terms: int = 30,
) -> tuple[list[Selection], dict]:
    """The one-step ``selections`` replaced by the held-out choice among ``how.generators``' candidates.

    Returns the new selections (``chosen_from = "held_out:<generator>"``) and a summary: the
    winning generator, its size and held-out error, the folds, and one row per candidate.
    """
    df, meta, episode, generators = data.df, data.meta, data.episode, how.generators
    outputs = [s.output for s in selections]
    search, f = held_out_search(df, meta, outputs, how.folds, how.holdout, episode, chunk_rows)
    lag = candidate_lag(meta["candidates"])
    noise_terms = None
    if noise_selections:
        noise_terms = {s.output: [t for t in s.terms if not is_noise(parse_term(t))] for s in noise_selections}
    full = None
    if "refined" in generators:
        full = training_segments(df, list(meta["candidates"]), outputs, meta.get("functions"), episode)
    choice = choose_candidate(search, f, selections, lag, how, noise_terms=noise_terms, max_terms=max_terms, full_segments=full)
    fits = search.least_squares(choice.chosen.terms)
    out = []
    for s in selections:
        m, ls = choice.models[s.output], fits[s.output]
        err_of = {r["term"]: r["err"] for r in s.path if r["pass"] == "forward"}
        refined = choice.chosen.generator == "refined"
        out.append(replace(
            s, terms=list(m.terms), coefficients=m.coefficients,
            std_errors=np.full(len(m.terms), np.nan) if refined else ls.std_errors,
            rss=ls.rss, sigma2=ls.sigma2, criterion_value=None,
            err=np.array([err_of.get(t, np.nan) for t in m.terms]), chosen_from=f"held_out:{choice.chosen.generator}",
            warnings=[*s.warnings, *choice.warnings],
        ))
    summary = {"generator": choice.chosen.generator, "n_terms": choice.chosen.size,
               "held_out_error": float(choice.chosen.error), "holdout": f.mode, "folds": f.n,
               "fold_ranges": f.ranges, "candidates": choice.rows(), "free_runs": search.evaluations}
    return out, summary
