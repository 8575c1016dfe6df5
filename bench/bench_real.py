"""Measured benchmark data and literature systems: narmax.ope against SysIdentPy's automatic methods.

Issue 21. On each measured data set in ``bench/data`` (see its README: where each comes from,
its licence, how it was cut) and on a suite of literature systems of known structure, every
method gets the identical candidate set (same lags, degree, constant) and the same training
rows, and is judged by the free-run (simulation) RRSE on the validation part:

    RRSE = sqrt(sum (y - y_sim)^2 / sum (y - mean(y))^2)

over the validation samples after the candidate set's largest lag (every method's free run
starts from the same real samples). A free run that diverges scores ``inf``.

Methods (each a row): ours with the current default (``narmax.ope`` defaults: BIC over 30),
ours with ``selection: free_run``, ours with ``noise_lags: 2``; SysIdentPy 0.9 FROLS with
least squares and with recursive least squares, each with BIC and AIC; MetaMSS with random
states 0, 1, 2; AOLS (it needs a term count: given the same cap as FROLS's ``n_info_values``).
For the literature systems the table also gives the rate of exact process-structure recovery
over (system, seed) pairs: the chosen process terms are exactly the true ones.

Printed per data set: RRSE, terms and time (seconds, identification only: for ours the
regressors and ope stages, for SysIdentPy ``fit``) per method, and the ratios of our RRSE to
the best automatic SysIdentPy method's and of SysIdentPy FROLS+BIC's time to ours.

    python bench/bench_real.py            # every real set, 7 systems x 5 seeds
    python bench/bench_real.py --quick    # 2 seeds, MetaMSS and AOLS on the small sets only
    python bench/bench_real.py --only real|literature
    python bench/bench_real.py --only real --sets dc_motor buck --ours "ours default (held_out_paired)"

SysIdentPy's results are kept in ``datasets/bench_real_sysidentpy.json`` (keyed by method, data
and candidate set; ``--no-cache`` recomputes them; ``--sid-only`` only fills the cache), so a
rerun of ours takes minutes, not the hour its MetaMSS on the F-16 takes.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_defaults import closed_loop  # noqa: E402  (y = 0.7 y1 - 0.2 y2 + 0.5 u1 + 0.1 u1^2 + w, u = r - 0.4 y)

from pipeline import SimpleContext, Table  # noqa: E402
from plugins.narmax.model import Model  # noqa: E402
from plugins.narmax.simulation.prediction import Segments, free_run  # noqa: E402
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors  # noqa: E402
from plugins.narmax.terms import canonical, format_term, is_noise, parse_term  # noqa: E402

DATA = ROOT / "bench" / "data"
#: SysIdentPy's results per (problem, method, data): recomputed only when the data, the candidate set or the
#: SysIdentPy version change (a full run of its methods takes about an hour here, MetaMSS on the F-16 most of it)
SID_CACHE = ROOT / "datasets" / "bench_real_sysidentpy.json"


# --------------------------------------------------------------------------- problems


@dataclass
class Problem:
    """One identification problem: training and validation data and the candidate set."""

    name: str
    train: pl.DataFrame
    valid: pl.DataFrame
    inputs: list[str]
    degree: int
    output_lags: int
    input_lags: int  # lags 1..input_lags of every input
    truth: list[str] | None = None  # true process terms (literature systems)
    max_terms: int = 30

    @property
    def max_lag(self) -> int:
        return max(self.output_lags, self.input_lags)

    def regressors(self) -> dict:
        return {"inputs": self.inputs, "output": "y", "degree": self.degree,
                "input_lags": list(range(1, self.input_lags + 1)), "output_lags": self.output_lags}

    @property
    def n_candidates(self) -> int:
        return math.comb(len(self.inputs) * self.input_lags + self.output_lags + self.degree, self.degree)


REAL_SETS = {
    # name: (file, inputs, degree, output lags, input lags, max_terms): the settings of the
    # published case studies (SysIdentPy's tutorials) for F-16, DC motor and buck converter;
    # the cascaded tanks (not seen while building the methods) take the DC motor's settings
    "f16": ("f16.parquet", ["x1", "x2"], 1, 20, 9, 39),
    "dc_motor": ("dc_motor.parquet", ["u"], 2, 5, 5, 30),
    "buck": ("buck.parquet", ["u"], 2, 2, 2, 15),
    "cascaded_tanks": ("cascaded_tanks.parquet", ["u"], 2, 5, 5, 30),
}


def real_problem(name: str) -> Problem:
    file, inputs, degree, ny, nu, max_terms = REAL_SETS[name]
    df = pl.read_parquet(DATA / file)
    part = lambda p: df.filter(pl.col("part") == p).select([*inputs, "y"])  # noqa: E731
    return Problem(name, part("train"), part("valid"), inputs, degree, ny, nu, max_terms=max_terms)


def _simulate(n: int, rng: np.random.Generator, step: Callable, u: np.ndarray | None = None,
              noise: float = 0.0) -> pl.DataFrame:
    """Run ``y[k] = step(y, u, e, k)`` from zeros; ``u`` uniform in [-1, 1] unless given."""
    u = rng.uniform(-1, 1, n) if u is None else u
    e = rng.normal(0, noise, n)
    y = np.zeros(n)
    for k in range(4, n):
        y[k] = step(y, u, e, k)
    return pl.DataFrame({"u": u, "y": y})


def ma_noise(n, rng):
    """SysIdentPy's quickstart with moving-average noise e = 0.8 nu(k-1) + nu(k), sigma 0.2."""
    def step(y, u, e, k):
        return 0.2 * y[k - 1] + 0.1 * y[k - 1] * u[k - 1] + 0.9 * u[k - 2] + 0.8 * e[k - 1] + e[k]
    return _simulate(n, rng, step, noise=0.2)


def narmax_lit(n, rng):
    """Billings (2013): y = 0.5 y1 + u2 + 0.1 u1^2 + 0.5 e1 + 0.2 u1 e2 + e, sigma 0.2."""
    def step(y, u, e, k):
        return 0.5 * y[k - 1] + u[k - 2] + 0.1 * u[k - 1] ** 2 + 0.5 * e[k - 1] + 0.2 * u[k - 1] * e[k - 2] + e[k]
    return _simulate(n, rng, step, noise=0.2)


def output_error(n, rng):
    """x = 0.6 x1 + 0.8 u1 - 0.3 x1 u1 (noise-free), measured y = x + v, v white, sigma 0.1."""
    u = rng.uniform(-1, 1, n)
    x = np.zeros(n)
    for k in range(1, n):
        x[k] = 0.6 * x[k - 1] + 0.8 * u[k - 1] - 0.3 * x[k - 1] * u[k - 1]
    return pl.DataFrame({"u": u, "y": x + rng.normal(0, 0.1, n)})


def nfir(n, rng):
    """y = u1 - 0.5 u2 + 0.3 u1 u3 + w, w white, sigma 0.05: no output term is true."""
    def step(y, u, e, k):
        return u[k - 1] - 0.5 * u[k - 2] + 0.3 * u[k - 1] * u[k - 3] + e[k]
    return _simulate(n, rng, step, noise=0.05)


def err_misleading(n, rng):
    """Piroddi and Spinelli (2003)-style: y = 0.75 y2 + 0.25 u1 - 0.2 y2 u1 + e with a slow AR(1)
    input u = 0.9 u1 + w, so y(k-1) explains most of y at one step (ERR's first pick) but is not true."""
    w = rng.uniform(-1, 1, n)
    u = np.zeros(n)
    for k in range(1, n):
        u[k] = 0.9 * u[k - 1] + w[k]
    def step(y, u, e, k):
        return 0.75 * y[k - 2] + 0.25 * u[k - 1] - 0.2 * y[k - 2] * u[k - 1] + e[k]
    return _simulate(n, rng, step, u=u, noise=0.02)


def piroddi_s2(n, rng):
    """Piroddi and Spinelli (2003) S2: y = 0.7 y1 u1 - 0.5 y2 + 0.6 u2^2 - 0.7 y2 u2^2 + e, sigma 0.063."""
    def step(y, u, e, k):
        return (0.7 * y[k - 1] * u[k - 1] - 0.5 * y[k - 2] + 0.6 * u[k - 2] ** 2
                - 0.7 * y[k - 2] * u[k - 2] ** 2 + e[k])
    return _simulate(n, rng, step, noise=0.063)


LITERATURE = {
    # name: (generator, samples, true process terms)
    "ma_noise": (ma_noise, 1000, ["y(k-1)", "y(k-1)*u(k-1)", "u(k-2)"]),
    "narmax_lit": (narmax_lit, 2000, ["y(k-1)", "u(k-2)", "u(k-1)^2"]),
    "output_error": (output_error, 1000, ["y(k-1)", "u(k-1)", "y(k-1)*u(k-1)"]),
    "nfir": (nfir, 500, ["u(k-1)", "u(k-2)", "u(k-1)*u(k-3)"]),
    "closed_loop": (closed_loop, 2000, ["y(k-1)", "y(k-2)", "u(k-1)", "u(k-1)^2"]),
    "err_misleading": (err_misleading, 1000, ["y(k-2)", "u(k-1)", "y(k-2)*u(k-1)"]),
    "piroddi_s2": (piroddi_s2, 1000, ["y(k-1)*u(k-1)", "y(k-2)", "u(k-2)^2", "y(k-2)*u(k-2)^2"]),
}


def literature_problem(name: str, seed: int) -> Problem:
    """Training data from ``seed``, validation data from an independent stream; 165 candidates
    (degree 3, output and input lags 1..4, constant)."""
    gen, n, truth = LITERATURE[name]
    train = gen(n, np.random.default_rng([21, seed]))
    valid = gen(n, np.random.default_rng([21, seed, 1]))
    return Problem(f"{name}/{seed}", train, valid, ["u"], 3, 4, 4, truth=truth, max_terms=30)


# --------------------------------------------------------------------------- scoring


def key(term: str) -> str:
    return format_term(canonical(parse_term(term)))


def process_terms(terms: list[str]) -> set[str]:
    return {key(t) for t in terms if not is_noise(parse_term(t))}


def rrse(actual: np.ndarray, predicted: np.ndarray) -> float:
    if not np.all(np.isfinite(predicted)):
        return math.inf
    den = float(np.sum((actual - actual.mean()) ** 2))
    return float(np.sqrt(np.sum((actual - predicted) ** 2) / den)) if den > 0 else math.inf


def free_run_rrse(model: Model, p: Problem) -> float:
    seg = Segments.from_arrays([{c: p.valid[c].to_numpy() for c in [*p.inputs, "y"]}])
    sim = free_run({"y": model}, seg)["y"][:, 0]
    return rrse(p.valid["y"].to_numpy()[p.max_lag:], sim[p.max_lag:])


@dataclass
class Result:
    method: str
    rrse: float
    terms: list[str]
    seconds: float
    note: str = ""
    extra: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- methods: ours


def ours(ope: dict) -> Callable[[Problem], Result]:
    def run(p: Problem) -> Result:
        ctx = SimpleContext()
        t0, c0 = time.perf_counter(), time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            regs = narmax_regressors({"data": Table(p.train)}, RegressorsParams(**p.regressors()), ctx)
            out = narmax_ope({"regressors": regs}, OpeParams(**{"max_terms": p.max_terms, **ope}), ctx)
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
        model = Model.from_table(out["model"])
        return Result("", free_run_rrse(model, p), list(model.process().terms), seconds,
                      note="; ".join(w[:60] for w in getattr(ctx, "warnings", [])[:1]),
                      extra={"cpu": cpu, "generator": model.meta.get("held_out_generator")})
    return run


DEFAULT = "ours default (held_out_paired)"
ONE_STEP = "ours one_step (bic)"
OURS = {
    DEFAULT: ours({}),
    ONE_STEP: ours({"selection": "one_step"}),
    "ours free_run": ours({"selection": "free_run"}),
    "ours noise_lags 2": ours({"selection": "one_step", "noise": {"lags": 2}}),
    "ours held_out": ours({"selection": "held_out"}),
}
#: the structure mode (literature systems only: it aims at the true terms, not at simulation)
OURS_STRUCTURE = {"ours structure (iOFR, EBIC)": ours({"selection": "structure"})}
OURS_REAL = {"ours held_out, 3 refined": ours({"selection": {"method": "held_out", "refine_structures": 3}})}


# --------------------------------------------------------------------------- methods: SysIdentPy


def _sid_terms(model, inputs: list[str]) -> list[str]:
    names = {1: "y", **{i + 2: name for i, name in enumerate(inputs)}}
    return [format_term([(names[int(c) // 1000], int(c) % 1000) for c in sorted(row) if c]) or "1"
            for row in model.final_model]


def _sid_fit_predict(make: Callable, p: Problem) -> Result:
    from sysidentpy.basis_function import Polynomial

    xlag = list(range(1, p.input_lags + 1))
    xlags = xlag if len(p.inputs) == 1 else [xlag] * len(p.inputs)
    model = make(xlag=xlags, ylag=p.output_lags, basis_function=Polynomial(degree=p.degree))
    X, y = p.train.select(p.inputs).to_numpy(), p.train["y"].to_numpy().reshape(-1, 1)
    Xv, yv = p.valid.select(p.inputs).to_numpy(), p.valid["y"].to_numpy().reshape(-1, 1)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        try:
            model.fit(X=X, y=y)
        except Exception as exc:  # noqa: BLE001 - a method failing on a data set is a result, not a crash
            return Result("", math.inf, [], time.perf_counter() - t0, note=f"fit failed: {exc!r}"[:80])
        seconds = time.perf_counter() - t0
        try:
            yhat = model.predict(X=Xv, y=yv).ravel()
        except (ValueError, OverflowError, FloatingPointError, np.linalg.LinAlgError):
            yhat = np.full(yv.size, np.inf)
    score = rrse(yv.ravel()[p.max_lag:], yhat[p.max_lag:])
    return Result("", score, _sid_terms(model, p.inputs), seconds)


def frols(estimator: str, criterion: str) -> Callable[[Problem], Result]:
    def run(p: Problem) -> Result:
        from sysidentpy.model_structure_selection import FROLS
        from sysidentpy.parameter_estimation import LeastSquares, RecursiveLeastSquares

        est = LeastSquares() if estimator == "ls" else RecursiveLeastSquares()
        n_info = min(p.max_terms, p.n_candidates)
        return _sid_fit_predict(lambda **kw: FROLS(order_selection=True, n_info_values=n_info, info_criteria=criterion,
                                                   estimator=est, err_tol=None, **kw), p)
    return run


def metamss(seed: int) -> Callable[[Problem], Result]:
    def run(p: Problem) -> Result:
        from sysidentpy.model_structure_selection import MetaMSS

        return _sid_fit_predict(lambda **kw: MetaMSS(random_state=seed, **kw), p)
    return run


def aols(p: Problem) -> Result:
    from sysidentpy.model_structure_selection import AOLS

    return _sid_fit_predict(lambda **kw: AOLS(k=min(p.max_terms, p.n_candidates), L=1, **kw), p)


SYSIDENTPY = {
    "sysidentpy FROLS LS bic": frols("ls", "bic"),
    "sysidentpy FROLS LS aic": frols("ls", "aic"),
    "sysidentpy FROLS RLS bic": frols("rls", "bic"),
    "sysidentpy FROLS RLS aic": frols("rls", "aic"),
    **{f"sysidentpy MetaMSS seed {s}": metamss(s) for s in range(3)},
    "sysidentpy AOLS": aols,
}
SLOW = {k for k in SYSIDENTPY if "MetaMSS" in k or "AOLS" in k}


def _problem_key(p: Problem, method: str) -> str:
    """What a SysIdentPy result depends on: the method, the candidate set, the data, SysIdentPy's version."""
    import sysidentpy

    h = hashlib.sha256()
    for df in (p.train, p.valid):
        h.update(df.write_ipc(None).getvalue())
    h.update(json.dumps([method, p.regressors(), p.max_terms, sysidentpy.__version__]).encode())
    return f"{p.name}|{method}|{h.hexdigest()[:16]}"


def cached(method: str, fn: Callable[[Problem], Result], use_cache: bool) -> Callable[[Problem], Result]:
    """``fn`` with its result kept in ``SID_CACHE`` (RRSE, terms, seconds of the run that computed it)."""
    def run(p: Problem) -> Result:
        store = json.loads(SID_CACHE.read_text()) if use_cache and SID_CACHE.exists() else {}
        k = _problem_key(p, method)
        if use_cache and k in store:
            r = store[k]
            return Result(method, r["rrse"], r["terms"], r["seconds"], note=(r["note"] + " (cached)").strip())
        r = fn(p)
        if use_cache:
            store = json.loads(SID_CACHE.read_text()) if SID_CACHE.exists() else {}
            store[k] = {"rrse": r.rrse, "terms": r.terms, "seconds": r.seconds,
                        "note": r.note}
            SID_CACHE.parent.mkdir(exist_ok=True)
            tmp = SID_CACHE.with_suffix(".tmp")
            tmp.write_text(json.dumps(store, indent=0))
            tmp.replace(SID_CACHE)
        return r
    return run


# --------------------------------------------------------------------------- running

USE_CACHE = True
WITH_SID = True


def sid_methods() -> dict[str, Callable[[Problem], Result]]:
    """SysIdentPy's methods, each cached on disk (``--no-cache`` recomputes them)."""
    return {name: cached(name, fn, USE_CACHE) for name, fn in SYSIDENTPY.items()}


def run_methods(p: Problem, methods: dict[str, Callable], skip: set[str] = frozenset()) -> list[Result]:
    results = []
    for name, fn in methods.items():
        if name in skip:
            continue
        r = fn(p)
        r.method = name
        results.append(r)
    return results


def best_sysidentpy(results: list[Result]) -> Result:
    sid = [r for r in results if r.method.startswith("sysidentpy")]
    return min(sid, key=lambda r: r.rrse)


def print_real(p: Problem, results: list[Result]) -> dict:
    best = best_sysidentpy(results)
    bic = next(r for r in results if r.method == "sysidentpy FROLS LS bic")
    print(f"\n{p.name}: {p.train.height} training, {p.valid.height} validation samples, {p.n_candidates} candidates "
          f"(degree {p.degree}, output lags {p.output_lags}, input lags 1..{p.input_lags})")
    print(f"  {'method':<32} {'RRSE':>8} {'terms':>5} {'time s':>8} {'cpu s':>7}  {'RRSE/best sid':>13} "
          f"{'sid bic time/ours':>17}")
    for r in results:
        ratio = r.rrse / best.rrse if math.isfinite(best.rrse) else math.nan
        speed = bic.seconds / r.seconds if r.method.startswith("ours") else math.nan
        cpu = r.extra.get("cpu", math.nan)
        print(f"  {r.method:<32} {r.rrse:8.4f} {len(r.terms):5d} {r.seconds:8.3f} {cpu:7.2f}  {ratio:13.3f} "
              f"{speed:17.1f}" + (f"  [{r.extra['generator']}]" if r.extra.get("generator") else "")
              + (f"  ({r.note})" if r.note else ""))
    print(f"  best automatic SysIdentPy: {best.method} ({best.rrse:.4f}); FROLS+BIC terms: {len(bic.terms)}")
    return {"best": best, "bic": bic}


def warm_up() -> None:
    """Run every method once on a tiny problem so imports and compilation stay out of the timings."""
    p = literature_problem("nfir", 0)
    small = Problem("warm-up", p.train.head(200), p.valid.head(200), ["u"], 2, 2, 2)
    run_methods(small, {**OURS, **{k: v for k, v in SYSIDENTPY.items() if k not in SLOW}})


def real_main(quick: bool, sets: list[str], ours_only: set[str] | None = None) -> None:
    print("== measured data sets (free-run RRSE on the validation part)")
    per_set = {}
    mine = {k: v for k, v in {**OURS, **OURS_REAL}.items() if ours_only is None or k in ours_only}
    for name in sets:
        p = real_problem(name)
        skip = SLOW if (quick and p.train.height > 2000) else set()
        results = run_methods(p, mine) + run_methods(p, sid_methods(), skip)
        print_real(p, results)
        per_set[name] = results
    summarise_real(per_set)


def summarise_real(per_set: dict[str, list[Result]]) -> None:
    """Every setting side by side: RRSE / best SysIdentPy per set, geometric mean, worst, against one-step BIC."""
    names = list(per_set)
    methods = [r.method for r in next(iter(per_set.values())) if r.method.startswith("ours")]
    print("\n== summary: RRSE / best automatic SysIdentPy (terms, seconds) per set; geometric mean and worst ratio")
    print("| setting | " + " | ".join(names) + " | geo. mean | worst | sets <= 0.95x | worst vs one-step |")
    print("|---|" + "---|" * (len(names) + 4))
    for m in methods:
        cells, ratios, vs_one = [], [], []
        for name in names:
            res = {r.method: r for r in per_set[name]}
            best, r = best_sysidentpy(per_set[name]), res[m]
            ratio = r.rrse / best.rrse
            ratios.append(ratio)
            if ONE_STEP in res:
                vs_one.append(r.rrse / res[ONE_STEP].rrse)
            cpu = r.extra.get("cpu")
            cells.append(f"{r.rrse:.4f} {ratio:.2f}x ({len(r.terms)}, {r.seconds:.1f} s"
                         + (f", cpu {cpu:.1f} s" if cpu is not None else "") + ")")
        geo = math.exp(np.mean(np.log(ratios))) if all(math.isfinite(x) and x > 0 for x in ratios) else math.inf
        worst_one = f"{max(vs_one):.3f}x" if vs_one else "-"
        print(f"| {m} | " + " | ".join(cells) + f" | {geo:.3f}x | {max(ratios):.2f}x | "
              f"{sum(x <= 0.95 for x in ratios)} of {len(ratios)} | {worst_one} |")
    best_cells = []
    for name in names:
        b = best_sysidentpy(per_set[name])
        best_cells.append(f"{b.rrse:.4f} {b.method.replace('sysidentpy ', '')} ({len(b.terms)}, {b.seconds:.1f} s)")
    print("| best SysIdentPy | " + " | ".join(best_cells) + " | 1 | 1 | - | - |")


def literature_main(quick: bool, ours_only: set[str] | None = None) -> None:
    seeds = range(2) if quick else range(5)
    print(f"\n== literature systems: 165 candidates, seeds {list(seeds)}; exact = chosen process terms are the true ones")
    methods = {**{k: v for k, v in {**OURS, **OURS_STRUCTURE}.items() if ours_only is None or k in ours_only},
               **(sid_methods() if WITH_SID else {})}
    skip = SLOW if quick else set()
    tally: dict[str, dict[str, list]] = {}
    for name in LITERATURE:
        for seed in seeds:
            p = literature_problem(name, seed)
            truth = {key(t) for t in p.truth}
            for r in run_methods(p, methods, skip):
                found = process_terms(r.terms)
                rows = tally.setdefault(r.method, {"exact": [], "rrse": [], "s": [], "spurious": [], "missed": [],
                                                   "cpu": []})
                rows["cpu"].append(r.extra.get("cpu", math.nan))
                rows["exact"].append(found == truth)
                rows["rrse"].append(r.rrse)
                rows["s"].append(r.seconds)
                rows["spurious"].append(len(found - truth))
                rows["missed"].append(len(truth - found))
                tally.setdefault(f"{r.method} @ {name}", {"exact": []})["exact"].append(found == truth)
    print(f"  {'method':<32} {'exact':>7} {'spurious':>8} {'missed':>6} {'med RRSE':>8} {'max s':>7} {'mean s':>7}"
          f" {'mean cpu s':>10}")
    for method, rows in tally.items():
        if "@" in method:
            continue
        print(f"  {method:<32} {sum(rows['exact']):3d}/{len(rows['exact']):<3d} {np.mean(rows['spurious']):8.2f}"
              f" {np.mean(rows['missed']):6.2f} {np.median(rows['rrse']):8.4f} {max(rows['s']):7.3f}"
              f" {np.mean(rows['s']):7.3f} {np.mean(rows['cpu']):10.3f}")
    print("  exact structure per system:")
    names = [m for m in tally if "@" not in m]
    print("  " + " " * 16 + " ".join(f"{m.replace('sysidentpy ', 'sid ')[:14]:>14}" for m in names))
    for system in LITERATURE:
        cells = [tally.get(f"{m} @ {system}", {"exact": []})["exact"] for m in names]
        print(f"  {system:<16}" + " ".join(f"{sum(c):>10d}/{len(c):<3d}" for c in cells))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds; MetaMSS and AOLS only on the small sets")
    ap.add_argument("--only", choices=["real", "literature"], help="run one part")
    ap.add_argument("--sets", nargs="*", default=list(REAL_SETS), help="real data sets to run")
    ap.add_argument("--ours", nargs="*", help="only these of our settings (default: all)")
    ap.add_argument("--no-cache", action="store_true", help=f"recompute SysIdentPy's results (cache: {SID_CACHE})")
    ap.add_argument("--no-sid", action="store_true", help="literature systems: ours only (no SysIdentPy rows)")
    ap.add_argument("--sid-only", action="store_true", help="only fill the SysIdentPy cache")
    args = ap.parse_args()
    global USE_CACHE, WITH_SID
    USE_CACHE, WITH_SID = not args.no_cache, not args.no_sid
    if args.sid_only:
        for name in args.sets:
            run_methods(real_problem(name), sid_methods())
        for name in LITERATURE if args.only != "real" else []:
            for seed in range(5):
                run_methods(literature_problem(name, seed), sid_methods())
        return
    warm_up()
    if args.only != "literature":
        real_main(args.quick, args.sets, set(args.ours) if args.ours else None)
    if args.only != "real":
        literature_main(args.quick, set(args.ours) if args.ours else None)


if __name__ == "__main__":
    main()
