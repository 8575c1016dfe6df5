"""A simulation-error search that cannot collapse: it starts from a good model and never ends worse.

The forward search of :mod:`simulation_error` starts from one term; on a high-order system
(the F-16 ground vibration data: 20 output lags) every partial model simulates badly or
diverges, no single added term helps enough, and it stops at ``y(n) = 0.97 y(n-1)`` (issue 21).
This search instead:

* starts from a given structure (``narmax.ope`` gives it the best one-step model by held-out
  simulation);
* in each round scores, in one batched free run, every removal of a term and every addition
  of a pool term (the one-step forward path), with the errors of :func:`held_out.fold_errors`,
  where a diverging run is scored by its saturated error, never infinity, so the search can
  pass through it;
* makes the removal that raises the error least while the rise stays within
  ``min_improvement`` of the current error (pruning in the spirit of Piroddi and Spinelli's
  SEMP: a term stays only when it is worth its keep), else the addition that lowers it most
  when that beats ``min_improvement``; stops when neither qualifies, a structure repeats, or
  after ``max_rounds``;
* returns the best structure it has seen that is no worse than the start, and when the
  structure it ends on is worse than the start it says so (``warnings``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from plugins.narmax.selection.free_run_scorer import ERROR_FLOOR, FreeRunScorer
from plugins.narmax.selection.held_out import fold_errors


@dataclass
class SearchResult:
    terms: dict[str, list[str]]
    error: float
    start_error: float
    log: list[dict] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def _margin(scores, i: int, j: int, min_improvement: float) -> float:
    """How much trials ``i`` and ``j`` must differ to count: one standard error of their difference, at least
    ``min_improvement`` of trial ``j``'s error (and the round-off floor)."""
    _, se = scores.difference(i, j)
    return max(se, float(scores.pooled[j]) * min_improvement, ERROR_FLOOR)


def _key(terms: Mapping[str, Sequence[str]]) -> tuple:
    return tuple((o, tuple(sorted(t))) for o, t in sorted(terms.items()))


def search_from(
    search: FreeRunScorer, start: Mapping[str, Sequence[str]], pool: Mapping[str, Sequence[str]], lag: int, *,
    min_improvement: float = 0.01, max_terms: int = 30, max_rounds: int | None = None,
) -> SearchResult:
    """Add and remove terms from ``start`` by the (held-out) simulation error of ``search`` (module docstring)."""
    terms = {o: list(start[o]) for o in search.outputs}
    current = fold_errors(search, [terms], lag)
    best = start_error = float(current.pooled[0])
    seen = {_key(terms)}
    best_terms, best_error = terms, best
    log = [{"step": "start", "output": None, "term": None, "error": best}]
    rounds = max_rounds if max_rounds is not None else 2 * max_terms
    for _ in range(rounds):
        removes = [(o, t) for o in search.outputs for t in terms[o] if len(terms[o]) > 1]
        adds = [(o, t) for o in search.outputs for t in pool[o] if t not in terms[o] and len(terms[o]) < max_terms]
        trials = [{**terms, o: [x for x in terms[o] if x != t]} for o, t in removes]
        trials += [{**terms, o: [*terms[o], t]} for o, t in adds]
        fresh = [i for i, tr in enumerate(trials) if _key(tr) not in seen]
        if not fresh:
            break
        errors = np.full(len(trials), np.inf)
        scored = fold_errors(search, [terms, *(trials[i] for i in fresh)], lag)
        errors[fresh] = scored.pooled[1:]
        margin = {i: _margin(scored, 1 + fresh.index(i), 0, min_improvement) for i in fresh}
        r = int(np.argmin(errors[: len(removes)])) if removes else -1
        a = len(removes) + int(np.argmin(errors[len(removes):])) if adds else -1
        if r >= 0 and np.isfinite(errors[r]) and errors[r] <= best + margin[r]:
            i, step = r, "prune"
        elif a >= 0 and np.isfinite(errors[a]) and errors[a] < best - margin[a]:
            i, step = a, "add"
        else:
            break
        terms, best = trials[i], float(errors[i])
        seen.add(_key(terms))
        move = (removes + adds)[i]
        log.append({"step": step, "output": move[0], "term": move[1], "error": best})
        if best < best_error or (best <= best_error + max(best_error * min_improvement, ERROR_FLOOR)
                                 and sum(map(len, terms.values())) < sum(map(len, best_terms.values()))):
            best_terms, best_error = terms, best
    warnings = []
    if best > start_error:
        warnings.append(f"the simulation-error search ended worse than it started ({best:.4g} > {start_error:.4g}); "
                        f"returning the best structure it saw ({best_error:.4g})")
    if best_error > start_error:
        best_terms, best_error = {o: list(start[o]) for o in search.outputs}, start_error
    return SearchResult(best_terms, best_error, start_error, log, warnings)
