"""Benchmark: our OPE (regressors + FROLS on a TSQR R factor) against SysIdentPy 0.9 FROLS.

Both run in this process on identical data, end to end from the raw series
(each builds its own candidate matrix), SysIdentPy with its least-squares
estimator. Printed: wall time of each (best of ``--repeat``), the ratio
SysIdentPy / ours, and whether the selected terms (in order) and the
coefficients agree. Cases:

* paper: 2,000 samples, 11 sector inputs, no lags, degree 2 (78 candidates);
* narx: 20,000 samples, 11 inputs, input and output lags 1..2, degree 2
  (325 candidates);

each for a fixed term count and for AIC over 30 terms. Targets (issue 5):
10x at a fixed term count, 20x with a criterion.

    /work/venv/bin/python bench/bench_ope.py [--quick] [--repeat N]
    /work/venv/bin/python bench/bench_ope.py --simulation-only [--quick]

Simulation-error selection (issue 12, ``simulation_error_section``): three coupled
perception models (d, alpha, beta of the exact unicycle under the hard-wired law with
noisy commands), 2,000 samples in 26 episodes, 286 candidates (the library of
configs/door_perception.yaml), one BLAS thread. Baseline in the same run: the one-step
OPE the selection starts from. Measured (loaded machine): one-step 0.38 s; free-run
selection 1.53 s (4.0x); with 2 folds 2.22 s (5.8x); target under 10 s.

Measured on the shared 2-core machine (quiet at the time; +-50% when loaded), full run;
terms identical and in the same order in every case, coefficients within 5e-15:

    case                         ours     (algorithm)  sysidentpy   ratio
    paper, 15 terms              0.003 s  direct        0.014 s      4.1x
    paper, aic over 30           0.006 s  tsqr          0.357 s     57.8x
    narx 20000, 15 terms         0.051 s  direct        0.938 s     18.3x
    narx 20000, aic over 30      0.085 s  direct       29.9 s      353x
    narx 20000, 15 terms, tsqr   0.205 s  tsqr          0.952 s      4.6x

The criterion target holds everywhere (SysIdentPy refits the whole ERR pass for
every model size: O(n_info^2) passes over the data; ours is one pass). The
fixed-count target holds on the large problem, where the direct left-looking
pass reads the 52 MB candidate matrix once per term while SysIdentPy's
Householder FROLS rewrites it at every step; it does not at the paper's size,
where both sides take milliseconds and ours is dominated by fixed costs
(building the 80-column regressor table, numpy's per-call overhead in 15
steps, assembling the model, path and alias tables). The forced-tsqr rows show
the other path: a QR of [X y] costs 2 N M^2 flops before the first term, which
pays back when several outputs, criteria or pruning share it.

Noise models (``--noise``, also run at the end of a full run; issue 12): our NARX and
NARMAX (``noise_lags: 2``, BIC over 15 terms) against SysIdentPy's FROLS with its
extended-least-squares estimator (``LeastSquares(unbiased=True)``, ``elag=2``) on the
literature systems, 3,000 samples, 15 and 165 candidates. Two runs this session, the
machine loaded by other work (times of the ope stage):

    case                        NARX     NARMAX            SysIdentPy ELS  true/spurious NARX, NARMAX, SysIdentPy
    literature, 15 candidates   0.003 s  0.014 s (5.3x)    0.113 s         (3, 1) (3, 0) (3, 1)
    literature, 165 candidates  0.007 s  0.040 s (5.4x)    0.868 s         (3, 7) (3, 1) (3, 7)
    quickstart, 15 candidates   0.004 s  0.023 s (5.9x)    0.183 s         (3, 1) (3, 0) (3, 1)
    quickstart, 165 candidates  0.018 s  0.077 s (4.2x)    2.691 s         (3, 5) (3, 0) (3, 5)

(the second run: 5.5-8.9x, slowest NARMAX 0.18 s). Under a second everywhere; the 3x
target against our NARX is not met: a NARMAX fit is the NARX start plus 2-4 selections on
the augmented candidates and a few cheap re-estimations (docs/identification.md).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

# one BLAS thread for both contenders: OpenBLAS's threads collapse (20x slower QRs measured) on a
# loaded 2-core machine, and a process pool, not BLAS threads, is how chunks run in parallel
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline import SimpleContext, Table  # noqa: E402
from plugins.narmax.model import Model  # noqa: E402
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors  # noqa: E402
from plugins.narmax.terms import format_term  # noqa: E402


def paper_data(n: int, rng: np.random.Generator) -> tuple[pl.DataFrame, dict]:
    """Correlated sector ranges and a polynomial steering command with noise."""
    base = rng.uniform(0.5, 4.0, (n, 1))
    u = np.clip(base + 0.6 * rng.standard_normal((n, 11)).cumsum(axis=1) / 3, 0.05, 4.0)
    w = (
        -0.7 + 0.67 * u[:, 0] - 0.11 * u[:, 1] + 0.37 * u[:, 2] + 0.83 * u[:, 10]
        + 0.012 * u[:, 0] * u[:, 1] - 0.09 * u[:, 3] * u[:, 10] + 0.02 * u[:, 6] * u[:, 10]
        + 0.05 * rng.standard_normal(n)
    )  # fmt: skip
    cols = {f"u{i + 1}": u[:, i] for i in range(11)}
    reg = {"inputs": list(cols), "output": "w", "degree": 2}
    return pl.DataFrame({**cols, "w": w}), reg


def narx_data(n: int, rng: np.random.Generator) -> tuple[pl.DataFrame, dict]:
    """A stable 11-input NARX system with cross terms and noise."""
    u = rng.uniform(-1, 1, (n, 11))
    y = np.zeros(n)
    e = 0.02 * rng.standard_normal(n)
    for k in range(2, n):
        y[k] = (
            0.5 * y[k - 1] - 0.2 * y[k - 2] + 0.4 * u[k - 1, 0] - 0.3 * u[k - 2, 3] + 0.25 * u[k - 1, 7]
            + 0.1 * y[k - 1] * u[k - 1, 1] - 0.15 * u[k - 1, 4] * u[k - 2, 9] + 0.05 * y[k - 2] ** 2 + e[k]
        )  # fmt: skip
    cols = {f"x{i + 1}": u[:, i] for i in range(11)}
    reg = {"inputs": list(cols), "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}
    return pl.DataFrame({**cols, "y": y}), reg


class PoolContext(SimpleContext):
    """A context whose map runs on the engine's process executor (TSQR chunks in parallel)."""

    def __init__(self, jobs: int):
        super().__init__()
        from pipeline.executors import ProcessExecutor

        self.executor = ProcessExecutor(jobs)

    def map(self, fn, items, desc: str = ""):
        return self.executor.map(fn, items)


def run_ours(df: pl.DataFrame, reg: dict, ope: dict, ctx: SimpleContext | None = None) -> tuple[Model, float, float]:
    ctx = ctx or SimpleContext()
    t0 = time.perf_counter()
    regs = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), ctx)
    t1 = time.perf_counter()
    out = narmax_ope({"regressors": regs}, OpeParams(**ope), ctx)
    t2 = time.perf_counter()
    return Model.from_table(out["model"]), t2 - t0, t2 - t1


def run_sysidentpy(df: pl.DataFrame, reg: dict, **kw) -> tuple[list[str], np.ndarray, float]:
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    inputs, out = reg["inputs"], reg["output"]
    X, y = df.select(inputs).to_numpy(), df[out].to_numpy().reshape(-1, 1)
    static = not reg.get("output_lags", 0) and reg.get("input_lags", 0) == 0
    if static:
        # SysIdentPy has no lag-0 inputs: feed x'(k) = u(k+1) with lag 1, so x'(k-1) = u(k) on
        # rows 1..N-1 (the caller fits ours on the same rows)
        X = np.vstack([X[1:], X[-1:]])
        model = FROLS(xlag=[[1]] * len(inputs), ylag=1, basis_function=Polynomial(degree=reg["degree"]),
                      estimator=LeastSquares(), model_type="NFIR", **kw)
    else:
        model = FROLS(xlag=[list(reg["input_lags"])] * len(inputs), ylag=reg["output_lags"],
                      basis_function=Polynomial(degree=reg["degree"]), estimator=LeastSquares(), **kw)
    shift = 1 if static else 0
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.fit(X=X, y=y)
    elapsed = time.perf_counter() - t0
    names = {1: out, **{i + 2: name for i, name in enumerate(inputs)}}
    terms = [
        format_term([(names[int(c) // 1000], int(c) % 1000 - shift) for c in sorted(row) if c])
        for row in model.final_model
    ]
    return terms, model.theta.ravel(), elapsed


def compare(label: str, df, reg, ope: dict, sid: dict, repeat: int, ctx=None) -> dict:
    ours_t, ope_t, sid_t = [], [], []
    static = not reg.get("output_lags", 0) and reg.get("input_lags", 0) == 0
    for _ in range(repeat):
        m, t, t_ope = run_ours(df.slice(1) if static else df, reg, ope, ctx)
        ours_t.append(t)
        ope_t.append(t_ope)
        terms, theta, ts = run_sysidentpy(df, reg, **sid)
        sid_t.append(ts)
    same_terms = list(m.terms) == terms
    k = min(len(terms), len(m.terms))
    prefix = sum(a == b for a, b in zip(m.terms[:k], terms[:k], strict=True))
    dcoef = float(np.max(np.abs(m.coefficients - theta))) if same_terms else float("nan")
    row = {
        "case": label,
        "ours_s": min(ours_t),
        "ours_ope_s": min(ope_t),
        "sysidentpy_s": min(sid_t),
        "ratio": min(sid_t) / min(ours_t),
        "terms": f"{len(m.terms)} vs {len(terms)}",
        "same_terms": same_terms,
        "common_prefix": prefix,
        "max_coef_diff": dcoef,
        "algorithm": m.meta.get("algorithm", "?"),
    }
    print(
        f"{label:<34} ours {row['ours_s']:7.3f}s (ope {row['ours_ope_s']:6.3f}s, {row['algorithm']:<6})"
        f"  sysidentpy {row['sysidentpy_s']:7.3f}s"
        f"  ratio {row['ratio']:6.1f}x  terms {row['terms']:<9} same order: {same_terms!s:<5}"
        f" (prefix {prefix})  max|dcoef| {dcoef:.1e}",
        flush=True,
    )
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="smaller data, one repeat")
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--noise", action="store_true", help="only the noise-model part (NARMAX vs SysIdentPy ELS)")
    args = ap.parse_args()
    repeat = args.repeat or (1 if args.quick else 3)
    if args.noise:
        run_ours(paper_data(200, np.random.default_rng(0))[0], paper_data(200, np.random.default_rng(0))[1],
                 {"criterion": "n_terms", "n_terms": 3})  # warm-up (imports)
        print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
        return noise_main(max(repeat, 5))
    rng = np.random.default_rng(0)
    n_paper, n_narx = (2000, 4000) if args.quick else (2000, 20000)
    paper, paper_reg = paper_data(n_paper, rng)
    narx, narx_reg = narx_data(n_narx, rng)
    run_ours(paper.slice(0, 200), paper_reg, {"criterion": "n_terms", "n_terms": 3})  # warm-up (imports)
    run_sysidentpy(paper.slice(0, 200), paper_reg, order_selection=False, n_terms=3)
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    print(f"paper: {n_paper} x 78 candidates; narx: {n_narx} x 325 candidates; best of {repeat}")
    small = max(repeat, 5 if args.quick else 20)  # millisecond cases: more repeats for a stable best
    rows = [
        compare("paper, 15 terms", paper, paper_reg, {"criterion": "n_terms", "n_terms": 15},
                {"order_selection": False, "n_terms": 15}, small),
        compare("paper, aic over 30", paper, paper_reg, {"criterion": "aic", "max_terms": 30},
                {"order_selection": True, "n_info_values": 30, "info_criteria": "aic"}, max(repeat, 3)),
        compare(f"narx {n_narx}, 15 terms", narx, narx_reg, {"criterion": "n_terms", "n_terms": 15},
                {"order_selection": False, "n_terms": 15}, repeat),
        compare(f"narx {n_narx}, aic over 30", narx, narx_reg, {"criterion": "aic", "max_terms": 30},
                {"order_selection": True, "n_info_values": 30, "info_criteria": "aic"}, repeat),
    ]  # fmt: skip
    rows.append(compare(f"narx {n_narx}, 15 terms, tsqr", narx, narx_reg,
                        {"criterion": "n_terms", "n_terms": 15, "algorithm": "tsqr"},
                        {"order_selection": False, "n_terms": 15}, repeat))  # fmt: skip
    pool = PoolContext(2)
    pool.map(abs, [1, 2])  # start the workers outside the timing
    rows.append(compare(f"narx {n_narx}, 15 terms, tsqr 2 procs", narx, narx_reg,
                        {"criterion": "n_terms", "n_terms": 15, "algorithm": "tsqr", "chunk_rows": (n_narx + 1) // 2},
                        {"order_selection": False, "n_terms": 15}, repeat, ctx=pool))  # fmt: skip
    pool.executor.close()
    default = rows[:4]  # algorithm "auto", what a user gets; the tsqr rows show the other path
    fixed = [r["ratio"] for r in default if "terms" in r["case"].split(",")[1]]
    crit = [r["ratio"] for r in default if "aic" in r["case"]]
    print(f"fixed term count: ratio {min(fixed):.1f}x..{max(fixed):.1f}x (target 10x)")
    print(f"information criterion: ratio {min(crit):.1f}x..{max(crit):.1f}x (target 20x)")
    agree = all(r["same_terms"] and r["max_coef_diff"] < 1e-8 for r in rows)
    print(f"terms identical and coefficients within 1e-8 in every case: {agree}")
    noise_main(max(repeat, 3))

# --------------------------------------------------------------------------- noise models (issue 12)

NOISE_SYSTEMS = {
    # y(k) = 0.5 y(k-1) + u(k-2) + 0.1 u(k-1)^2 + 0.5 e(k-1) + 0.2 u(k-1) e(k-2) + e(k) (Billings 2013)
    "literature": {"y(k-1)": 0.5, "u(k-2)": 1.0, "u(k-1)^2": 0.1},
    # SysIdentPy's quickstart, get_siso_data(colored_noise=True): e(k) = 0.8 nu(k-1) + nu(k)
    "quickstart": {"y(k-1)": 0.2, "y(k-1)*u(k-1)": 0.1, "u(k-2)": 0.9},
}


def noise_data(system: str, n: int, rng: np.random.Generator, sigma: float = 0.2) -> pl.DataFrame:
    """One of NOISE_SYSTEMS driven by uniform input in [-1, 1] and Gaussian noise of std ``sigma``."""
    u, nu, y = rng.uniform(-1, 1, n), rng.normal(0, sigma, n), np.zeros(n)
    if system == "literature":
        for k in range(2, n):
            y[k] = 0.5 * y[k - 1] + u[k - 2] + 0.1 * u[k - 1] ** 2 + 0.5 * nu[k - 1] + 0.2 * u[k - 1] * nu[k - 2] + nu[k]
    else:
        e = np.r_[nu[:2], 0.8 * nu[1:-1] + nu[2:]]
        for k in range(2, n):
            y[k] = 0.2 * y[k - 1] + 0.1 * y[k - 1] * u[k - 1] + 0.9 * u[k - 2] + e[k]
    return pl.DataFrame({"u": u, "y": y})


def _structure(terms: list[str], truth: dict[str, float]) -> tuple[int, int]:
    """(true process terms found, spurious process terms), noise terms ``e(..)`` left out."""
    from plugins.narmax.terms import canonical, is_noise, parse_term

    key = lambda t: format_term(canonical(parse_term(t)))  # noqa: E731
    proc = {key(t) for t in terms if not is_noise(parse_term(t))}
    true = {key(t) for t in truth}
    return len(proc & true), len(proc - true)


def compare_noise(label: str, df: pl.DataFrame, reg: dict, truth: dict, ope: dict, repeat: int) -> dict:
    """Our NARX and NARMAX (same data, same rules) against SysIdentPy FROLS with its ELS estimator."""
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS
    from sysidentpy.parameter_estimation import LeastSquares

    narx_t, narmax_t, sid_t = [], [], []
    for _ in range(repeat):
        narx, _, t = run_ours(df, reg, {k: v for k, v in ope.items() if not k.startswith("noise")})
        narx_t.append(t)
        narmax, _, t = run_ours(df, reg, ope)
        narmax_t.append(t)
        model = FROLS(xlag=list(reg["input_lags"]), ylag=reg["output_lags"], elag=ope["noise_lags"],
                      basis_function=Polynomial(degree=reg["degree"]), estimator=LeastSquares(unbiased=True),
                      info_criteria=ope["criterion"], n_info_values=ope["max_terms"])
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model.fit(X=df["u"].to_numpy().reshape(-1, 1), y=df["y"].to_numpy().reshape(-1, 1))
        sid_t.append(time.perf_counter() - t0)
    names = {1: "y", 2: "u"}
    sid_terms = [format_term([(names[int(c) // 1000], int(c) % 1000) for c in sorted(row) if c])
                 for row in model.final_model]
    row = {
        "case": label,
        "narx_s": min(narx_t),
        "narmax_s": min(narmax_t),
        "sysidentpy_els_s": min(sid_t),
        "narmax_over_narx": min(narmax_t) / min(narx_t),
        "narx": _structure(list(narx.terms), truth),
        "narmax": _structure(list(narmax.terms), truth),
        "sysidentpy_els": _structure(sid_terms, truth),
        "noise_terms": list(narmax.noise().terms),
        "iterations": narmax.meta.get("noise_iterations"),
    }
    print(
        f"{label:<34} NARX {row['narx_s']:6.3f}s  NARMAX {row['narmax_s']:6.3f}s ({row['narmax_over_narx']:4.1f}x,"
        f" {row['iterations']} it)  sysidentpy ELS {row['sysidentpy_els_s']:6.3f}s"
        f"  true/spurious: NARX {row['narx']}, NARMAX {row['narmax']}, sysidentpy {row['sysidentpy_els']}"
        f"  noise {', '.join(row['noise_terms']) or '-'}",
        flush=True,
    )
    return row


def noise_main(repeat: int) -> None:
    """The noise-model part: times (ope stage only) and structure correctness on the literature systems."""
    rng = np.random.default_rng(1)
    small = {"inputs": ["u"], "output": "y", "degree": 2, "input_lags": [1, 2], "output_lags": 2}
    large = {"inputs": ["u"], "output": "y", "degree": 3, "input_lags": [1, 2, 3, 4], "output_lags": 4}
    ope = {"criterion": "bic", "max_terms": 15, "noise_lags": 2}
    print("noise models: 3,000 samples, BIC over 15 terms; times are the ope stage; true/spurious = process terms")
    rows = []
    for system, truth in NOISE_SYSTEMS.items():
        df = noise_data(system, 3000, rng)
        deg = 2 if system == "literature" else 1
        rows.append(compare_noise(f"{system}, 15 candidates", df, small, truth, {**ope, "noise_degree": deg}, repeat))
        rows.append(compare_noise(f"{system}, 165 candidates", df, large, truth, {**ope, "noise_degree": deg}, repeat))
    worst = max(r["narmax_over_narx"] for r in rows)
    slowest = max(r["narmax_s"] for r in rows)
    print(f"NARMAX / NARX time: at most {worst:.1f}x (target 3x); slowest NARMAX {slowest:.3f}s (target < 1 s)")




# --------------------------------------------------------------------------- simulation-error selection (issue 12)

PERCEPTION_FUNCTIONS = {"sin_alpha": "sin(alpha)", "cos_alpha": "cos(alpha)", "sin_beta": "sin(beta)",
                        "cos_beta": "cos(beta)", "inv_d": "1/d"}  # fmt: skip


def perception_data(samples: int, rng: np.random.Generator) -> pl.DataFrame:
    """Coupled d, alpha, beta of the exact unicycle (dt 0.25 s) under the hard-wired law with noisy commands.

    Episodes start 2-3.5 m from the door and end 0.3 m before its centre (where the polar
    coordinates become singular), until ``samples`` rows; features carry laser-like noise.
    """
    parts, total, ep = [], 0, 0
    while total < samples:
        d, a, b = rng.uniform(2.0, 3.5), rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5)
        rows = []
        while d > 0.3 and len(rows) < min(150, samples - total):
            v = d / 40 + 0.1 + rng.normal(0, 0.03)
            w = b / 2 - a / 4 + rng.normal(0, 0.15)
            rows.append((d, a, b, v, w))
            s = v * np.sin(a) / d
            d, a, b = d - 0.25 * v * np.cos(a), a + 0.25 * (w + s), b - 0.25 * s
        arr = np.array(rows) + rng.normal(0, [0.005, 0.01, 0.01, 0, 0], (len(rows), 5))
        parts.append(pl.DataFrame(arr, schema=["d", "alpha", "beta", "v", "omega"]).with_columns(episode=pl.lit(ep)))
        total, ep = total + len(rows), ep + 1
    return pl.concat(parts)


def simulation_error_section(quick: bool) -> None:
    """Free-run selection of three coupled perception models (2,000 samples, 286 candidates), one core.

    Baseline in the same run: the one-step OPE (BIC) on the same candidate table, which the
    free-run selection starts from; printed: both times, their ratio, the free-run errors.
    """
    rng = np.random.default_rng(1)
    df = perception_data(1000 if quick else 2000, rng)
    reg = {"inputs": ["v", "omega"], "input_lags": [1], "output": ["d", "alpha", "beta"], "output_lags": 1,
           "degree": 3, "functions": PERCEPTION_FUNCTIONS}  # fmt: skip
    table = narmax_regressors({"data": Table(df)}, RegressorsParams(**reg), SimpleContext())
    print(f"simulation-error selection: {df.height} samples in {df['episode'].n_unique()} episodes x "
          f"{len(table.meta['candidates'])} candidates, 3 coupled outputs, "
          f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    base = None
    for label, params in (("one-step OPE (bic)", {}), ("free-run selection", {"selection": "free_run"}),
                          ("free-run, 2 folds", {"selection": {"method": "free_run", "folds": 2}})):
        ctx = SimpleContext()
        t0 = time.perf_counter()
        out = narmax_ope({"regressors": table}, OpeParams(criterion="bic", **params), ctx)
        dt = time.perf_counter() - t0
        base = base or dt
        err = ctx.metrics.get("simulation.free_run_error")
        print(f"  {label:22s} {dt:6.2f} s  {dt / base:5.1f}x" + (f"  free-run error {err:.4f}" if err else ""))
        terms = out["model"].df.group_by("output", maintain_order=True).agg(pl.col("term"))
        for o, ts in terms.iter_rows():
            print(f"      {o}: {', '.join(ts)}")
    print("  target: free-run selection under 10 s on one core")


if __name__ == "__main__":
    if "--simulation-only" in sys.argv:
        simulation_error_section("--quick" in sys.argv)
    else:
        main()
        simulation_error_section("--quick" in sys.argv)
