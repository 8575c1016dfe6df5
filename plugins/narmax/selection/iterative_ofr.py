"""Iterative orthogonal forward regression: the forward pass restarted from each selected term.

Guo, Guo and Billings (2015), "An iterative orthogonal forward regression algorithm",
International Journal of Systems Science 46(5). The forward pass (FROLS/ERR) commits to its
first term, the one that explains most of the output alone; on a slowly varying input, or when
a lagged output is a proxy of the true terms (Piroddi and Spinelli's S2, the ERR-misleading
system of ``bench/bench_real.py``), that term is wrong and every later step compensates for it.
iOFR therefore:

1. runs the forward pass: structure ``S``;
2. for every term ``t`` of ``S``, restarts the forward pass with ``t`` forced first (the other
   candidates orthogonalised against ``t`` on the R factor, so a restart costs one forward
   pass, never a pass over the data);
3. keeps, among ``S`` and the restarts, the structure with the lowest information criterion of
   its least-squares fit, and repeats 2-3 from it until the structure no longer changes (at
   most ``MAX_ROUNDS`` rounds).

Every path (the first and each restart) is cut at the prefix with the lowest criterion
(``score``): by default the extended BIC of Chen and Chen (2008), BIC plus ``2 log C(M, k)``
for ``k`` terms out of ``M`` candidates, which stays consistent when the candidates are many
(165 on the literature systems, where BIC keeps several noise-fitting terms).

Exact: every structure's least-squares fit and criterion value. Heuristic: the restarts only
force terms the forward pass selected (the paper's first variant), so a true term the pass
never reached can still be missed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from math import lgamma

import numpy as np

from plugins.narmax.estimation.least_squares import least_squares
from plugins.narmax.estimation.r_factor import r_factor
from plugins.narmax.selection.select import select_model
from plugins.narmax.types import DEFAULT_RULES, Rules, Selection

MAX_ROUNDS = 5
#: Information criteria iOFR compares structures by (of a least-squares fit with k terms on n rows).
SCORES = {
    "bic": lambda rss, n, k, m: n * np.log(max(rss, 1e-300) / n) + k * np.log(n),
    "aic": lambda rss, n, k, m: n * np.log(max(rss, 1e-300) / n) + 2 * k,
    # extended BIC (Chen and Chen 2008, gamma = 1): BIC plus 2 log C(M, k), consistent when the candidates are many
    "ebic": lambda rss, n, k, m: (n * np.log(max(rss, 1e-300) / n) + k * np.log(n)
                                  + 2 * (lgamma(m + 1) - lgamma(k + 1) - lgamma(m - k + 1))),
}


def _path(A: np.ndarray, b: np.ndarray, names: Sequence[str], n: int, forced: int | None, depth: int) -> list[int]:
    """The forward path (up to ``depth`` terms), with candidate ``forced`` first when given: the other
    candidates and ``b`` orthogonalised against it on the R factor."""
    index = {c: i for i, c in enumerate(names)}
    if forced is None:
        sel = select_model(A, b, names, n, rules=Rules("n_terms", n_terms=min(depth, len(names))))
        return [index[t] for t in sel.terms]
    q = A[:, forced] / (np.linalg.norm(A[:, forced]) or 1.0)
    A2 = A - np.outer(q, q @ A)
    A2[:, forced] = 0.0
    b2 = b - q * (q @ b)
    sel = select_model(A2, b2, names, n, rules=Rules("n_terms", n_terms=min(depth - 1, len(names) - 1) or 1))
    return [forced, *(index[t] for t in sel.terms if index[t] != forced)]


def _best_prefix(A: np.ndarray, b: np.ndarray, n: int, path: list[int], score: str) -> tuple[float, list[int]]:
    """The prefix of ``path`` with the lowest ``score`` of its least-squares fit, and that value."""
    crit, m = SCORES[score], A.shape[1]
    values = [crit(least_squares(A, b, path[:k], n).rss, n, k, m) for k in range(1, len(path) + 1)]
    k = int(np.argmin(values)) + 1
    return float(values[k - 1]), path[:k]


def iterative_ofr(A: np.ndarray, b: np.ndarray, names: Sequence[str], n: int, *, output: str = "y",
                  max_terms: int = 30, score: str = "ebic") -> tuple[Selection, list[dict]]:
    """One output's iOFR structure (module docstring) as a :class:`Selection`, and the log of its rounds.

    ``A``, ``b`` are the R factor's candidate block and the output's column. Every path's size is
    the prefix with the lowest ``score`` (:data:`SCORES`).
    """
    best, current = _best_prefix(A, b, n, _path(A, b, names, n, None, max_terms), score)
    log = [{"round": 0, "forced": None, "score": best, "n_terms": len(current)}]
    for round_ in range(MAX_ROUNDS):
        tried = [(*_best_prefix(A, b, n, _path(A, b, names, n, t, max_terms), score), t) for t in current]
        v, cols, t = min(tried, key=lambda s: (s[0], len(s[1])))
        log.append({"round": round_ + 1, "forced": names[t], "score": v, "n_terms": len(cols)})
        if not v < best - 1e-9:
            break
        best, current = v, cols
    sel = select_model(A[:, current], b, [names[i] for i in current], n, output=output,
                       rules=Rules("n_terms", n_terms=len(current)))
    return replace(sel, chosen_from="iofr"), log


def iofr_select(A: np.ndarray, b: np.ndarray, names: Sequence[str], n: int, *, output: str = "y",
                rules: Rules = DEFAULT_RULES, score: str = "ebic", **_unused) -> Selection:
    """:func:`iterative_ofr` with :func:`select_model`'s signature (the stopping rule is ``score``'s, so of the
    rules only ``max_terms`` is read): the selector of the structure mode, NARX or inside extended least squares."""
    return iterative_ofr(A, b, names, n, output=output, max_terms=rules.max_terms, score=score)[0]


def structure_selection(df, candidates: Sequence[str], outputs: Sequence[str], *, max_terms: int = 30,
                        chunk_rows: int = 50_000, score: str = "ebic") -> list[Selection]:
    """``narmax.ope``'s ``selection: structure`` without a noise model: one iOFR selection per output on the
    R factor of ``[X Y]`` (module docstring)."""
    candidates, outputs = list(candidates), list(outputs)
    R = r_factor(df, [*candidates, *outputs], chunk_rows)
    m = len(candidates)
    return [iofr_select(R[:, :m], R[:, m + j], candidates, df.height, output=o, rules=Rules(max_terms=max_terms),
                        score=score)
            for j, o in enumerate(outputs)]
