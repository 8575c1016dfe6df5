"""Strategy ``held_out_paired`` (``narmax.ope``'s default, issue 33): the one-step model unless a candidate beats it.

The candidates are the held-out choice's (``selection/choice.py``); each is scored on repeated
time-block splits and compared with the one-step choice on the same folds, and the one-step
model is kept unless a candidate simulates clearly better (a paired standard-error rule,
``selection/repeated_held_out.py``). With a noise model asked for, its guarded selections are
the noise generator's, the anchor is their process part and the other candidates come from the
NARX path; when the anchor is kept, the NARMAX model itself is returned. A record too short for
the default split gets the one-step model, with a warning saying so.
"""

from __future__ import annotations

from plugins.narmax.identification import noise_model
from plugins.narmax.identification.held_out import record_candidates
from plugins.narmax.identification.one_step import one_step_selections
from plugins.narmax.identification.protocol import MapFn
from plugins.narmax.selection.outputs import select_from_table
from plugins.narmax.selection.repeated_held_out import GENERATORS, PairedHeldOut, paired_selection
from plugins.narmax.terms import is_noise, parse_term
from plugins.narmax.types import CandidateTable, Chosen, HeldOutPaired, IdentSpec

#: The summary's entries reported as metrics (``held_out.<name>``) and kept in the metadata (``held_out_<name>``).
METRIC_KEYS = ("generator", "n_terms", "held_out_error", "anchor_error", "gain", "gain_se", "free_runs")
META_KEYS = ("generator", "n_terms", "held_out_error", "anchor_error", "gain", "gain_se", "reason", "holdout",
             "folds", "repeats", "units", "fold_ranges")


def _generators(data: CandidateTable, how: HeldOutPaired) -> list[str]:
    """The generators asked for; by default all, without noise where the candidates exclude variables per output
    (the noise model ignores those exclusions)."""
    if how.generators is not None:
        return list(how.generators)
    return [g for g in GENERATORS if not (g == "noise" and data.meta.get("exclude"))]


def choose(data: CandidateTable, spec: IdentSpec, map_fn: MapFn | None = None) -> Chosen:
    """The :class:`~plugins.narmax.identification.protocol.Strategy` of this module."""
    how: HeldOutPaired = spec.strategy
    generators, outputs = _generators(data, how), list(data.outputs)
    first = noise_model.choose(data, spec, map_fn) if how.noise is not None else Chosen(
        one_step_selections(data, spec, map_fn))
    selections, noise_sel, anchor = first.selections, None, None
    if "noise" in generators:  # as selection held_out: the given noise model, else a 2-lag moving average
        noise_sel = selections if how.noise is not None else [
            s for s, _ in noise_model.noise_selections(data, spec, how.generator_noise)]
    if how.noise is not None:  # the candidates are NARX models; the anchor is the NARMAX model's process part
        anchor = {s.output: [t for t in s.terms if not is_noise(parse_term(t))] for s in selections}
        selections = select_from_table(data.df, data.candidates, outputs, spec.rules, chunk_rows=spec.chunk_rows,
                                       algorithm=spec.algorithm)
    paired = PairedHeldOut(folds=how.folds, repeats=how.repeats, threshold=how.threshold, refine=how.refine,
                           generators=tuple(generators), min_improvement=how.min_improvement,
                           max_terms=spec.rules.max_terms)
    chosen, summary = paired_selection(data.df, data.meta, selections, paired, noise_selections=noise_sel,
                                       episode=data.episode, chunk_rows=spec.chunk_rows, anchor=anchor)
    if summary.get("skipped"):  # a record too short for the default split: the one-step model, with a warning
        extra = {"selection": "held_out_paired", "held_out_generator": "one_step", "held_out_reason": summary["reason"]}
        metrics = {"held_out.generator": "one_step"}
    else:
        metrics = {f"held_out.{k}": summary[k] for k in METRIC_KEYS}
        record_candidates(chosen, summary["candidates"])
        extra = {"selection": "held_out_paired", **{f"held_out_{k}": summary[k] for k in META_KEYS}}
    if extra["held_out_generator"] == "one_step" and how.noise is not None:  # the NARMAX model itself
        return Chosen(first.selections, first.fits, extra=extra, metrics=metrics, noise=first.noise)
    return Chosen(chosen, extra=extra, metrics=metrics)
