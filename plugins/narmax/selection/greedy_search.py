"""A greedy simulation-error search from each output's first path term: add, then prune.

In the spirit of Piroddi and Spinelli (2003, simulation error minimisation with pruning):

1. **Pool.** The one-step forward pass gives each output its ordered path of up to
   ``max_terms`` terms: the candidates this search considers.
2. **Forward selection by simulation error.** Each output starts from the first term of its
   path; each step adds the pool term (to whichever output) that lowers the *joint*
   simulation error most, while it lowers it by more than ``min_improvement`` of the current
   value (a rule stated in the config).
3. **Pruning.** Each term of every output is tried out; the removal that raises the joint
   simulation error least is made while that rise stays below ``min_improvement`` of the
   current value, until no removal qualifies.

Heuristic: greedy additions then greedy removals explore a small part of the structures; it
can miss a term the forward pass never ranked. ``add_prune_search`` starts from a good model
instead and cannot collapse below it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from plugins.narmax.selection.free_run_scorer import ERROR_FLOOR, FreeRunScorer


def select_by_simulation(
    search: FreeRunScorer,
    paths: Mapping[str, Sequence[str]],
    *,
    max_terms: int = 30,
    min_improvement: float = 0.01,
    prune: bool = True,
) -> tuple[dict[str, list[str]], float]:
    """Steps 2-3 of the module docstring: forward selection from the pool, then pruning.

    Each output starts from the first term of its one-step path. A forward step tries
    every pool term missing from every output and keeps the one that lowers the joint
    simulation error most, while it lowers it by more than ``min_improvement`` (a
    fraction of the current error). Each step scores all its candidate structures in
    one batched free run (:meth:`FreeRunScorer.batch_errors`), never one loop per
    candidate.
    """
    terms = {o: list(paths[o][:1]) for o in search.outputs}
    best = search.score(terms)
    search.log.append({"step": "start", "output": None, "term": None, "error": best})
    while sum(len(t) for t in terms.values()) < max_terms * len(terms):
        moves = [(o, t) for o in search.outputs for t in paths[o] if t not in terms[o] and len(terms[o]) < max_terms]
        if not moves:
            break
        trials = [{**terms, o: [*terms[o], t]} for o, t in moves]
        errors = search.batch_errors(trials)
        i = int(np.argmin(errors))
        if not errors[i] < best - _relative_margin(best, min_improvement):
            break
        best, terms = float(errors[i]), trials[i]
        search.log.append({"step": "add", "output": moves[i][0], "term": moves[i][1], "error": best})
    while prune:
        moves = [(o, t) for o in search.outputs for t in terms[o] if len(terms[o]) > 1]
        if not moves:
            break
        trials = [{**terms, o: [x for x in terms[o] if x != t]} for o, t in moves]
        errors = search.batch_errors(trials)
        i = int(np.argmin(errors))
        if not errors[i] <= best + _relative_margin(best, min_improvement):  # a term stays only when worth its keep
            break
        best, terms = float(errors[i]), trials[i]
        search.log.append({"step": "prune", "output": moves[i][0], "term": moves[i][1], "error": best})
    return terms, best



def _relative_margin(error: float, min_improvement: float) -> float:
    """How much a term must change the joint error to count (relative, with the round-off floor)."""
    return max(error * min_improvement, ERROR_FLOOR) if np.isfinite(error) else 0.0
