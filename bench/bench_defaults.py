"""Evidence for narmax.ope's defaults: which stopping rule and pruning find the true structure.

On systems with a known structure, for each rule (criterion aic or bic, prune
none or backward, one-step selection; and narmax.ope's default, the paired held-out
choice of issue 33, which is a simulation mode, not a structure mode) over five seeds (0..4, not chosen): the true terms found,
the spurious terms kept, and how often the structure is exact. Data sets:

* correlated: 11 strongly correlated "laser sector" ranges (the coarse-coding
  situation of the paper's section 3.4), a degree-2 steering command with 8
  true terms, 2,000 samples, 78 candidates (bench_ope's paper data);
* coloured: SysIdentPy's quickstart system with e(k) = 0.8 nu(k-1) + nu(k),
  3,000 samples, as NARX and as NARMAX (noise_lags 2);
* literature: y = 0.5 y(k-1) + u(k-2) + 0.1 u(k-1)^2 + 0.5 e(k-1) + 0.2 u(k-1) e(k-2) + e,
  3,000 samples, NARX and NARMAX (noise_lags 2, noise_degree 2);
* closed loop: y = 0.7 y(k-1) - 0.2 y(k-2) + 0.5 u(k-1) + 0.1 u(k-1)^2 + w under the
  proportional feedback u(k) = r(k) - 0.4 y(k), r piecewise constant, 3,000 samples.

Printed: a Markdown table (docs/identification.md holds this run's copy).

    .venv/bin/python bench/bench_defaults.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_ope import NOISE_SYSTEMS, noise_data, paper_data  # noqa: E402

from pipeline import SimpleContext, Table  # noqa: E402
from plugins.narmax.model import Model  # noqa: E402
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors  # noqa: E402
from plugins.narmax.terms import canonical, format_term, parse_term  # noqa: E402

SISO = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}
PAPER_TRUE = ["1", "u1(k)", "u2(k)", "u3(k)", "u11(k)", "u1(k)*u2(k)", "u4(k)*u11(k)", "u7(k)*u11(k)"]
CLOSED_TRUE = ["y(k-1)", "y(k-2)", "u(k-1)", "u(k-1)^2"]
#: (criterion, prune, selection): the one-step rules, and narmax.ope's default (held_out_paired, issue 33)
RULES = [("aic", "none", "one_step"), ("aic", "backward", "one_step"), ("bic", "none", "one_step"),
         ("bic", "backward", "one_step"), ("bic", "none", "held_out_paired")]


def key(term: str) -> str:
    return format_term(canonical(parse_term(term)))


def closed_loop(n: int, rng: np.random.Generator) -> pl.DataFrame:
    r = np.repeat(rng.uniform(-1, 1, n // 5 + 1), 5)[:n]
    w = rng.normal(0, 0.05, n)
    y, u = np.zeros(n), np.zeros(n)
    for k in range(n):
        if k >= 2:
            y[k] = 0.7 * y[k - 1] - 0.2 * y[k - 2] + 0.5 * u[k - 1] + 0.1 * u[k - 1] ** 2 + w[k]
        u[k] = r[k] - 0.4 * y[k]
    return pl.DataFrame({"u": u, "y": y})


def datasets(seed: int):
    """(name, data, regressors params, true process terms, noise params) per data set."""
    rng = np.random.default_rng(seed)
    paper, paper_reg = paper_data(2000, rng)
    quick, lit = noise_data("quickstart", 3000, rng), noise_data("literature", 3000, rng)
    loop = closed_loop(3000, rng)
    yield "correlated sectors", paper, paper_reg, PAPER_TRUE, {}
    yield "coloured, NARX", quick, SISO, list(NOISE_SYSTEMS["quickstart"]), {}
    yield "coloured, NARMAX", quick, SISO, list(NOISE_SYSTEMS["quickstart"]), {"noise": {"lags": 2}}
    yield "literature, NARX", lit, SISO, list(NOISE_SYSTEMS["literature"]), {}
    yield "literature, NARMAX", lit, SISO, list(NOISE_SYSTEMS["literature"]), {"noise": {"lags": 2, "degree": 2}}
    yield "closed loop", loop, SISO, CLOSED_TRUE, {}


def main() -> None:
    seeds = range(5)
    tally: dict[tuple[str, str, str], list[tuple[int, int, bool]]] = {}
    for seed in seeds:
        for name, df, reg, truth, noise in datasets(seed):
            ctx = SimpleContext()
            regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), ctx)
            true = {key(t) for t in truth}
            for criterion, prune, selection in RULES:
                params = OpeParams(criterion=criterion, prune=prune, selection=selection, **noise)
                t0 = time.process_time()
                m = Model.from_table(narmax_ope({"regressors": regs}, params, ctx)["model"]).process()
                cpu = time.process_time() - t0
                got = {key(t) for t in m.terms}
                found, spurious = len(got & true), len(got - true)
                tally.setdefault((name, criterion, prune, selection), []).append((found, spurious, got == true, cpu))
    n_true = {name: len(truth) for name, _, _, truth, _ in datasets(0)}
    print(f"| data set | rule | true terms found (of {len(seeds)} runs) | spurious terms (mean) | exact structure "
          "| cpu s (mean) |")
    print("|---|---|---|---|---|---|")
    for (name, criterion, prune, selection), rows in tally.items():
        found = np.mean([r[0] for r in rows])
        spurious = np.mean([r[1] for r in rows])
        exact = sum(r[2] for r in rows)
        rule = criterion + (", prune backward" if prune == "backward" else "")
        rule = "default (held_out_paired, bic)" if selection == "held_out_paired" else rule
        print(f"| {name} | {rule} | {found:.1f} / {n_true[name]} | {spurious:.1f} | {exact} / {len(rows)} "
              f"| {np.mean([r[3] for r in rows]):.3f} |")


if __name__ == "__main__":
    main()
