"""Which model ``narmax.ope`` returns with ``selection: held_out``: generators of candidates, and the choice rule.

Candidate structures (joint over the outputs of a coupled set) come from generators, each
cheap on the R factor the one-step pass already has:

* ``one_step``: every size along the one-step ERR path (the first ``k`` terms of each
  output's forward path, ``k = 1 .. max_terms``), and the stopping rule's own choice;
* ``pruned``: every size along backward elimination from the whole forward path;
* ``noise``: the process part of the NARMAX selection (process and noise terms chosen
  together, so a noise term can take the place of a proxy process term), when given;
* ``simulation``: the add-and-prune search of :mod:`simulation_search`, started from the
  best of the candidates above;
* ``refined``: the chosen structure (and, with ``refine_count > 1``, the best structures of
  larger sizes on a geometric grid) with coefficients refined on the simulation error
  (:mod:`~plugins.narmax.estimation.shooting`), per fold on the other folds' segments; they
  compete under the same rule, so a refinement is kept only where it lowers the held-out error.

Every candidate is scored by :func:`held_out.fold_errors` (coefficients fitted without the
fold it is scored on). **The rule** (the one-standard-error rule of cross-validation): among
the candidates whose held-out error exceeds the lowest by at most one standard error of the
difference (by batch means over contiguous batches of samples, since free-run errors are
autocorrelated), or by ``min_improvement`` of the lowest when that is larger, the one with
the fewest terms; ties go to the lower error. A term must therefore improve the held-out
simulation by more than the noise in that comparison to be kept, the rule the simulation
search uses to add one. The chosen structure is refitted
by least squares on all training rows (or refined on all of them, when ``refined`` won).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from plugins.narmax.estimation.shooting import refine_by_shooting
from plugins.narmax.model import Model
from plugins.narmax.selection.add_prune_search import search_from
from plugins.narmax.selection.free_run_scorer import ERROR_FLOOR, FreeRunScorer
from plugins.narmax.selection.held_out import Folds, fold_errors
from plugins.narmax.selection.pruning import backward_eliminate
from plugins.narmax.types import HeldOut, Selection


@dataclass
class Candidate:
    generator: str
    terms: dict[str, list[str]]
    error: float = np.inf
    folds: np.ndarray | None = None
    batches: np.ndarray | None = None  # share of the error per batch of contiguous samples (held_out.Scores)
    coefficients: list | None = None  # per fold {output: (n_folds, n_terms)} for refined candidates

    @property
    def size(self) -> int:
        return sum(len(t) for t in self.terms.values())


@dataclass
class Choice:
    chosen: Candidate
    models: dict[str, Model]
    candidates: list[Candidate]
    warnings: list[str] = field(default_factory=list)

    def rows(self) -> list[dict]:
        """One row per distinct candidate: generator, size, held-out error, whether chosen."""
        return [{"generator": c.generator, "n_terms": c.size, "held_out_error": float(c.error),
                 "selected": c is self.chosen, "terms": "; ".join(f"{o}: {', '.join(t)}" for o, t in c.terms.items())}
                for c in self.candidates]


def forward_paths(selections: Sequence[Selection]) -> dict[str, list[str]]:
    return {s.output: [r["term"] for r in s.path if r["pass"] == "forward"] or list(s.terms) for s in selections}


def path_structures(search: FreeRunScorer, selections: Sequence[Selection]) -> list[Candidate]:
    """The ``one_step`` and ``pruned`` generators (module docstring)."""
    paths = forward_paths(selections)
    longest = max(len(p) for p in paths.values())
    out = [Candidate("one_step", {s.output: list(s.terms) for s in selections})]
    out += [Candidate("one_step", {o: p[: min(k, len(p))] for o, p in paths.items()}) for k in range(1, longest + 1)]
    m = len(search.candidates)
    index = {c: i for i, c in enumerate(search.candidates)}
    pruned: dict[str, dict[int, list[str]]] = {}
    for j, o in enumerate(search.outputs):
        cols = [index[t] for t in paths[o]]
        steps = backward_eliminate(search.R[:, :m], search.R[:, m + j], cols) if len(cols) > 1 else []
        pruned[o] = {len(st.kept): [search.candidates[i] for i in st.kept] for st in steps}
    sizes = sorted({k for p in pruned.values() for k in p})
    for k in sizes:
        out.append(Candidate("pruned", {o: pruned[o].get(k, paths[o][:k]) for o in search.outputs}))
    return out


def unique_candidates(cands: Sequence[Candidate], seen: set | None = None) -> list[Candidate]:
    """The candidates with terms for every output, each structure once (``seen``: structures already
    taken, updated in place, so candidates added later are checked against the earlier ones)."""
    seen = set() if seen is None else seen
    out = []
    for c in cands:
        key = tuple((o, tuple(sorted(t))) for o, t in sorted(c.terms.items()))
        if key not in seen and all(c.terms.values()):
            seen.add(key)
            out.append(c)
    return out


def score(search: FreeRunScorer, cands: list[Candidate], lag: int) -> None:
    """Held-out errors of structures (LS per fold), in one batched free run."""
    todo = [c for c in cands if c.folds is None]
    if todo:
        _store(todo, fold_errors(search, [c.terms for c in todo], lag))


def _store(cands: Sequence[Candidate], scores) -> None:
    for j, c in enumerate(cands):
        c.error, c.folds, c.batches = float(scores.pooled[j]), scores.per_fold[j], scores.batches[j]


def standard_error(c: Candidate, best: Candidate) -> float:
    """The standard error of ``c.error - best.error`` by batch means (0 when either diverged)."""
    d = c.batches - best.batches
    if d.size < 2 or not np.all(np.isfinite(d)):
        return 0.0
    return float(np.sqrt(d.size) * d.std(ddof=1))


def pick(cands: Sequence[Candidate], min_improvement: float) -> Candidate:
    """The rule: the fewest terms among the candidates whose held-out error exceeds the lowest by at most one
    standard error of the difference (or ``min_improvement`` of the lowest, if larger); ties to the lower error."""
    finite = [c for c in cands if np.isfinite(c.error)]
    if not finite:
        return cands[0]
    best = min(finite, key=lambda c: c.error)
    near = [c for c in finite
            if c.error - best.error <= max(standard_error(c, best), best.error * min_improvement, ERROR_FLOOR)]
    return min(near, key=lambda c: (c.size, c.error))


#: Sizes of the ``refined`` generator's grid grow by this factor from the chosen structure's.
REFINE_GROWTH = 1.5


def refine_targets(cands: Sequence[Candidate], chosen: Candidate, count: int = 1) -> list[Candidate]:
    """The chosen structure and, per size on a grid growing by ``REFINE_GROWTH`` up to the largest candidate, the
    best-scoring structure of that size (``count`` in all): least squares on the data (one-step) favours
    fewer terms than simulation-optimal coefficients can use, so larger structures get the chance too."""
    best_of: dict[int, Candidate] = {}
    for c in sorted((c for c in cands if np.isfinite(c.error)), key=lambda c: c.error):
        best_of.setdefault(c.size, c)
    targets, size = [chosen], chosen.size
    largest = max(best_of, default=chosen.size)
    while len(targets) < count and size < largest:
        size = min(max(int(np.ceil(size * REFINE_GROWTH)), size + 1), largest)
        near = min((k for k in best_of if k >= size), default=None)
        if near is not None and best_of[near] not in targets:
            targets.append(best_of[near])
            size = near
    return targets


def refined_candidate(search: FreeRunScorer, base: Candidate, folds: Folds, lag: int) -> Candidate:
    """The ``refined`` generator: per fold, coefficients refined on the other folds' segments, scored held out."""
    per_fold: dict[str, np.ndarray] = {o: np.zeros((folds.n, len(base.terms[o]))) for o in search.outputs}
    for f in range(folds.n):
        models = {o: Model(o, tuple(base.terms[o]), search.theta(o, base.terms[o], f), meta=search.meta)
                  for o in search.outputs}
        train = search.seg.select(np.flatnonzero(folds.seg_fold != f))
        better = refine_by_shooting(models, train)
        for o in search.outputs:
            per_fold[o][f] = better[o].coefficients
    c = Candidate("refined", base.terms, coefficients=[per_fold])
    _store([c], fold_errors(search, [base.terms], lag, coefficients=[per_fold]))
    return c


def choose(
    search: FreeRunScorer, folds: Folds, selections: Sequence[Selection], lag: int, how: HeldOut, *,
    noise_terms: Mapping[str, Sequence[str]] | None = None, max_terms: int = 30, full_segments=None,
) -> Choice:
    """Generate, score and choose (module docstring) with ``how``'s generators, margin and refinement count.

    ``full_segments`` are all training segments (for refining).
    """
    generators, min_improvement, refine_count = how.generators, how.min_improvement, how.refine_structures
    warnings: list[str] = []
    cands: list[Candidate] = []
    if "one_step" in generators or "pruned" in generators:
        cands += [c for c in path_structures(search, selections) if c.generator in generators]
    if "noise" in generators and noise_terms:
        cands.append(Candidate("noise", {o: list(noise_terms[o]) for o in search.outputs}))
    if not cands:
        cands.append(Candidate("one_step", {s.output: list(s.terms) for s in selections}))
    cands = unique_candidates(cands)
    score(search, cands, lag)
    if "simulation" in generators:
        start = pick(cands, min_improvement)
        found = search_from(search, start.terms, forward_paths(selections), lag, min_improvement=min_improvement,
                            max_terms=max_terms)
        warnings += found.warnings
        cands = unique_candidates([*cands, Candidate("simulation", found.terms)])
        score(search, cands, lag)
    chosen = pick(cands, min_improvement)
    if "refined" in generators:
        refined = [refined_candidate(search, c, folds, lag) for c in refine_targets(cands, chosen, refine_count)]
        cands += refined
        chosen = pick(cands, min_improvement)
    models = final_models(search, chosen, full_segments)
    return Choice(chosen, models, cands, warnings)


def final_models(search: FreeRunScorer, chosen: Candidate, full_segments) -> dict[str, Model]:
    """The chosen structure fitted on all training rows (least squares; refined again when ``refined`` won)."""
    fits = search.least_squares(chosen.terms)
    models = {o: Model(o, tuple(chosen.terms[o]), fits[o].theta, fits[o].std_errors, meta=search.meta)
              for o in search.outputs}
    if chosen.generator == "refined" and full_segments is not None:
        # from the mean of the folds' refined coefficients, at the full horizon only: it is near the optimum
        start = {o: m.replace(coefficients=chosen.coefficients[0][o].mean(axis=0)) for o, m in models.items()}
        models = refine_by_shooting(start, full_segments, horizon=int(full_segments.lengths.max()))
    return models
