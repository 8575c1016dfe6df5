"""A held-out choice that holds on short records: repeated time-block folds, paired with the one-step choice.

Issue 33. The held-out choice of :mod:`choice` (3 folds, the one-standard-error rule towards
fewer terms) lost to the one-step BIC model on the short measured records: on 500 samples the
held-out error of 3 folds is too noisy to tell the candidates apart, and the rule's step
towards fewer terms kept 15 terms where BIC's 30 simulate better. This module changes three
things and keeps the candidates (:func:`choice.path_structures`, the noise model's process
terms, the simulation search, refined coefficients):

1. **More folds, repeated.** ``folds`` time blocks (default :data:`AUTO_FOLDS`, fewer when the
   rows do not allow them), and on records shorter than :data:`SHORT_RECORD` rows the split is
   repeated ``repeats`` times with the block boundaries moved by ``r / repeats`` of a block
   (:func:`held_out.make_folds` ``shift``). Every (repeat, fold) is a *unit*: a candidate's
   error on a unit is its free-run error over that fold with coefficients fitted on the other
   folds' rows (:func:`held_out.fold_errors`).
2. **A paired comparison with the one-step choice.** The stopping rule's model (the *anchor*)
   is kept unless a candidate beats it clearly: its mean unit difference to the anchor,
   over the units both were scored on, is below ``-threshold`` standard errors of that mean
   difference (the corrected standard error of Nadeau and Bengio 2003: the units share rows, so
   their differences are correlated; :func:`paired`) and below ``-min_improvement`` of the anchor's mean error. Among the candidates
   that clear it, the one with the largest mean gain is chosen. The default therefore never
   trades the one-step model for one that is only as good held out (the loss of issue 21 on
   the DC motor: a 15-term model within one standard error of the best, where the anchor
   simulated better).
3. **Refined coefficients where they lower the held-out error.** The best structures (the
   chosen one and larger ones, ``refine`` in all; by default :data:`LINEAR_REFINE` for a linear
   candidate set, whose refinement has an exact Jacobian by filtering, else 1) get coefficients
   refined on the simulation error per fold of the first repeat; they compete under the same
   paired rule on those units. A refined final model that diverges in a free run over the
   training segments is reported and replaced by its least-squares coefficients.

The summary records why: the anchor's error, the winner's mean gain and its standard error,
the units, and one row per candidate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.model import Model
from plugins.narmax.selection.add_prune_search import search_from
from plugins.narmax.selection.choice import (
    Candidate,
    forward_paths,
    path_structures,
    refine_targets,
    refined_candidate,
    unique_candidates,
)
from plugins.narmax.selection.free_run_scorer import FreeRunScorer, training_segments
from plugins.narmax.selection.held_out import (
    Folds,
    candidate_lag,
    fold_errors,
    held_out_search,
    make_folds,
)
from plugins.narmax.simulation.prediction import free_run, set_max_lag
from plugins.narmax.terms import is_noise, parse_term
from plugins.narmax.types import Selection

#: Time blocks of the default split (fewer when a record is too short for them).
AUTO_FOLDS = 5
#: Records with fewer training rows than this get their split repeated (``repeats`` default 2).
SHORT_RECORD = 5000
#: Structures refined by default when every candidate is linear (constant and single lagged variables).
LINEAR_REFINE = 3
GENERATORS = ("one_step", "pruned", "noise", "simulation", "refined")


class TooShort(InputError):
    """The default split does not fit the record (no folds were asked for): the caller keeps the one-step model."""


@dataclass(frozen=True)
class PairedHeldOut:
    """The strategy's settings (a value: ``PairedHeldOut(folds=5)``); None means the stated default rule."""

    folds: int | None = None  # None: AUTO_FOLDS, or as many as the shortest episode allows (at least 2)
    repeats: int | None = None  # None: 2 below SHORT_RECORD training rows, else 1
    threshold: float = 1.0  # standard errors of the paired difference a candidate must beat the anchor by
    refine: int | None = None  # structures refined; None: LINEAR_REFINE for a linear candidate set, else 1
    generators: tuple[str, ...] = GENERATORS
    min_improvement: float = 0.01
    max_terms: int = 30  # the simulation search's cap per output

    def __post_init__(self) -> None:
        if self.folds is not None and self.folds < 2:
            raise InputError(f"held_out folds must be >= 2; got {self.folds}", source="narmax.ope")
        if self.repeats is not None and self.repeats < 1:
            raise InputError(f"held_out repeats must be >= 1; got {self.repeats}", source="narmax.ope")
        unknown = [g for g in self.generators if g not in GENERATORS]
        if unknown:
            raise InputError(f"unknown generator(s) {unknown}; choose from {', '.join(GENERATORS)}", source="narmax.ope")


def is_linear(candidates: Sequence[str]) -> bool:
    """Whether every candidate is the constant or one lagged variable to the first power."""
    for c in candidates:
        f = parse_term(c)
        if len(f) > 1 or (f and f[0].power != 1):
            return False
    return True


def resolve(spec: PairedHeldOut, df: pl.DataFrame, lag: int, episode: str, candidates: Sequence[str]) -> tuple[int, int, int]:
    """The folds, repeats and refined-structure count the stated rules give for these training rows."""
    repeats = spec.repeats if spec.repeats is not None else (2 if df.height < SHORT_RECORD else 1)
    refine = spec.refine if spec.refine is not None else (LINEAR_REFINE if is_linear(candidates) else 1)
    if spec.folds is not None:
        return spec.folds, repeats, refine
    ep = df.get_column(episode) if episode in df.columns else pl.Series(np.zeros(df.height, np.int64))
    shortest = int(ep.value_counts().get_column("count").min()) if df.height else 0
    allowed = shortest // (2 * lag + 2)
    if allowed < 2:
        raise TooShort(f"the shortest episode has {shortest} rows: two time blocks need {2 * (2 * lag + 2)} with "
                         f"lags up to {lag}; use fewer lags or selection: one_step", source="narmax.ope")
    folds = min(AUTO_FOLDS, allowed)
    fit_rows = df.height - -(-df.height // folds) - lag * folds
    if fit_rows <= len(candidates):
        raise TooShort(f"{df.height} training rows leave about {fit_rows} to fit {len(candidates)} candidates in "
                         f"each of {folds} folds; use fewer lags or selection: one_step", source="narmax.ope")
    return folds, repeats, refine


@dataclass
class Units:
    """The repeated splits: per repeat a search (segments = that split's held-out pieces) and its folds."""

    searches: list[FreeRunScorer]
    folds: list[Folds]
    lag: int  # the candidates' largest lag: samples before it in each piece are not scored

    @property
    def n(self) -> int:
        return sum(f.n for f in self.folds)

    def errors(self, trials: Sequence[Mapping[str, Sequence[str]]]) -> np.ndarray:
        """Least-squares held-out errors, shape ``(len(trials), n_units)``: every repeat's folds side by side."""
        return np.hstack([fold_errors(s, trials, self.lag).per_fold for s in self.searches])


def repeated_units(df: pl.DataFrame, meta: Mapping, outputs: Sequence[str], folds: int, repeats: int,
                   episode: str, chunk_rows: int) -> Units:
    """One held-out search per repeat of the time-block split (boundaries moved by ``r / repeats`` of a block)."""
    searches, fs = [], []
    mode = "auto" if repeats == 1 else "blocks"
    for r in range(repeats):
        s, f = held_out_search(df, meta, outputs, folds, mode, episode, chunk_rows, shift=r / repeats)
        searches.append(s)
        fs.append(f)
    return Units(searches, fs, candidate_lag(meta["candidates"]))


@dataclass
class Scored:
    """A candidate with its unit errors (NaN on units it was not scored on)."""

    candidate: Candidate
    units: np.ndarray
    gain: float = 0.0  # mean unit difference to the anchor (negative: better)
    se: float = 0.0

    @property
    def error(self) -> float:
        return float(np.nanmean(self.units))


def paired(c: np.ndarray, anchor: np.ndarray, folds: int) -> tuple[float, float, int]:
    """Mean of ``c - anchor`` over the units both have, its standard error, and the number of units.

    The units of cross-validation share training rows (and the repeats share held-out rows), so
    their differences are correlated and ``sd / sqrt(J)`` understates the error of their mean.
    The standard error is Nadeau and Bengio's (2003) corrected one for ``J`` resampled splits
    that each hold out ``1 / folds`` of the data: ``sd * sqrt(1 / J + 1 / (folds - 1))``.
    """
    d = (c - anchor)[np.isfinite(c) & np.isfinite(anchor)]
    if d.size == 0:
        return np.inf, 0.0, 0
    if d.size == 1:
        return float(d.mean()), 0.0, 1
    return float(d.mean()), float(d.std(ddof=1) * np.sqrt(1 / d.size + 1 / max(folds - 1, 1))), int(d.size)


def paired_pick(scored: Sequence[Scored], anchor: Scored, threshold: float, min_improvement: float,
                folds: int) -> Scored:
    """The module docstring's rule 2: the anchor unless a candidate beats it clearly; then the largest gain."""
    clear = []
    for s in scored:
        s.gain, s.se, _ = paired(s.units, anchor.units, folds)
        base = float(np.nanmean(anchor.units[np.isfinite(s.units)])) if np.isfinite(s.units).any() else np.inf
        if s is not anchor and s.gain < -threshold * s.se and s.gain < -min_improvement * base:
            clear.append(s)
    return min(clear, key=lambda s: (s.gain, s.candidate.size)) if clear else anchor


@dataclass
class PairedChoice:
    chosen: Scored
    anchor: Scored
    scored: list[Scored]
    models: dict[str, Model]
    warnings: list[str] = field(default_factory=list)


def choose_paired(units: Units, selections: Sequence[Selection], spec: PairedHeldOut, refine: int, *,
                  noise_terms: Mapping[str, Sequence[str]] | None, full_segments,
                  anchor: Mapping[str, Sequence[str]] | None = None) -> PairedChoice:
    """Generate the candidates, score them on every unit, choose by the paired rule, fit the final models.

    ``anchor`` is the one-step choice's structure (default: the ``selections``' terms; the NARMAX
    model's process terms when the stage has a noise model)."""
    gens, seen, warnings = spec.generators, set(), []
    cands = [c for c in path_structures(units.searches[0], selections) if c.generator in gens]
    anchor_c = Candidate("one_step", {s.output: list(anchor[s.output] if anchor else s.terms) for s in selections})
    cands = unique_candidates([anchor_c, *cands], seen)
    if "noise" in gens and noise_terms:
        cands += unique_candidates([Candidate("noise", {o: list(noise_terms[o]) for o in units.searches[0].outputs})], seen)
    scored = [Scored(c, e) for c, e in zip(cands, units.errors([c.terms for c in cands]), strict=True)]
    anchor = scored[0]
    chosen = paired_pick(scored, anchor, spec.threshold, spec.min_improvement, units.folds[0].n)
    if "simulation" in gens:
        found = search_from(units.searches[0], chosen.candidate.terms, forward_paths(selections), units.lag,
                            min_improvement=spec.min_improvement, max_terms=spec.max_terms)
        warnings += found.warnings
        new = unique_candidates([Candidate("simulation", found.terms)], seen)
        scored += [Scored(c, e) for c, e in zip(new, units.errors([c.terms for c in new]), strict=True)]
        chosen = paired_pick(scored, anchor, spec.threshold, spec.min_improvement, units.folds[0].n)
    if "refined" in gens and refine > 0:
        scored += _refined(units, scored, chosen, refine)
        chosen = paired_pick(scored, anchor, spec.threshold, spec.min_improvement, units.folds[0].n)
    models, more = final_models(units.searches[0], chosen.candidate, full_segments)
    return PairedChoice(chosen, anchor, scored, models, warnings + more)


def _refined(units: Units, scored: Sequence[Scored], chosen: Scored, count: int) -> list[Scored]:
    """Refined candidates scored on the first repeat's folds (NaN on the other repeats' units)."""
    for s in scored:
        s.candidate.error = s.error
    targets = refine_targets([s.candidate for s in scored], chosen.candidate, count)
    first = units.folds[0].n
    out = []
    for base in targets:
        c = refined_candidate(units.searches[0], base, units.folds[0], units.lag)
        row = np.full(units.n, np.nan)
        row[:first] = c.folds
        out.append(Scored(c, row))
    return out


def final_models(search: FreeRunScorer, chosen: Candidate, full_segments) -> tuple[dict[str, Model], list[str]]:
    """The chosen structure fitted on all training rows; a refined fit that diverges falls back to least squares."""
    from plugins.narmax.selection.choice import final_models as fit_final

    models = fit_final(search, chosen, full_segments)
    if chosen.generator != "refined" or full_segments is None:
        return models, []
    sim = free_run(models, full_segments)
    mask = full_segments.valid()
    mask[: set_max_lag(models)] = False
    if all(np.all(np.isfinite(sim[o][mask])) for o in models):
        return models, []
    plain = fit_final(search, Candidate("least_squares", chosen.terms), None)
    return plain, ["the refined coefficients diverge in a free run over the training data; "
                   "returning the structure's least-squares coefficients"]


def paired_selection(
    df, meta: Mapping, selections: Sequence[Selection], spec: PairedHeldOut = PairedHeldOut(), *,
    noise_selections: Sequence[Selection] | None = None, episode: str = "episode", chunk_rows: int = 50_000,
    anchor: Mapping[str, Sequence[str]] | None = None,
) -> tuple[list[Selection], dict]:
    """``narmax.ope``'s default selection: the one-step ``selections`` replaced by the paired held-out choice.

    Returns the new selections (``chosen_from = "held_out:<generator>"``) and a summary that says
    why (module docstring).
    """
    from dataclasses import replace

    outputs = [s.output for s in selections]
    candidates = list(meta["candidates"])
    lag = candidate_lag(candidates)
    try:
        folds, repeats, refine = resolve(spec, df, lag, episode, candidates)
    except TooShort as exc:  # the default on a record too short for it: the one-step model, said so
        note = f"held-out choice skipped, the one-step model is returned: {exc.detail}"
        return [replace(s, warnings=[*s.warnings, note]) for s in selections], {"generator": "one_step",
                                                                               "reason": note, "skipped": True}
    make_folds(df, folds, "auto" if repeats == 1 else "blocks", lag, episode)  # a bad setting fails here, clearly
    units = repeated_units(df, meta, outputs, folds, repeats, episode, chunk_rows)
    noise_terms = ({s.output: [t for t in s.terms if not is_noise(parse_term(t))] for s in noise_selections}
                   if noise_selections else None)
    full = training_segments(df, candidates, outputs, meta.get("functions"), episode) if "refined" in spec.generators else None
    choice = choose_paired(units, selections, spec, refine, noise_terms=noise_terms, full_segments=full,
                           anchor=anchor)
    fits = units.searches[0].least_squares(choice.chosen.candidate.terms)
    gen = choice.chosen.candidate.generator
    out = []
    for s in selections:
        m, ls = choice.models[s.output], fits[s.output]
        err_of = {r["term"]: r["err"] for r in s.path if r["pass"] == "forward"}
        out.append(replace(
            s, terms=list(m.terms), coefficients=m.coefficients,
            std_errors=ls.std_errors if m.std_errors is not None else np.full(len(m.terms), np.nan),
            rss=ls.rss, sigma2=ls.sigma2, criterion_value=None,
            err=np.array([err_of.get(t, np.nan) for t in m.terms]), chosen_from=f"held_out:{gen}",
            warnings=[*s.warnings, *choice.warnings],
        ))
    summary = _summary(choice, units, folds, repeats)
    return out, summary


def _summary(choice: PairedChoice, units: Units, folds: int, repeats: int) -> dict:
    """Why the choice is what it is: the anchor, the winner's paired gain, the units, one row per candidate."""
    c = choice.chosen
    rows = [{"generator": s.candidate.generator, "n_terms": s.candidate.size, "held_out_error": s.error,
             "selected": s is c, "terms": "; ".join(f"{o}: {', '.join(t)}" for o, t in s.candidate.terms.items())}
            for s in choice.scored]
    kept = c is choice.anchor
    reason = ("no candidate beat the one-step choice by more than its paired standard error" if kept else
              f"{c.candidate.generator} ({c.candidate.size} terms) beat the one-step choice by {-c.gain:.4g} "
              f"(paired standard error {c.se:.3g})")
    return {"generator": c.candidate.generator, "n_terms": c.candidate.size, "held_out_error": c.error,
            "anchor_error": choice.anchor.error, "gain": -c.gain, "gain_se": c.se, "reason": reason,
            "holdout": units.folds[0].mode, "folds": folds, "repeats": repeats, "units": units.n,
            "fold_ranges": units.folds[0].ranges, "candidates": rows,
            "free_runs": sum(s.evaluations for s in units.searches)}
