"""Free-run simulation: ours (plugins.narmax.simulation.prediction) against SysIdentPy 0.9's, same model, same run.

Cases
-----
- ``single``: one series of 5,000 samples of the issue's nonlinear NARX system
  y(k) = -0.605 y(k-1) - 0.163 y(k-2)^2 + 0.588 u(k-1) - 0.240 u(k-2) (target: 10x).
- ``wide``: a model with 11 inputs, lags 2, degree 2, 20 terms, 5,000 samples.
- ``episodes``: 60 episodes of 100 samples (the paper's 60 trajectories), which SysIdentPy
  simulates one by one and we step all at once (vectorised) or loop over on floats.
- ``one_step``: one-step-ahead prediction of the single series.

Both sides get the same model (SysIdentPy's ``SimulateNARMAX`` with
``estimate_parameter=False``, our :class:`Model`) and the same initial conditions; the
times are the best of several repetitions and include our model compilation. The output
says whether the predictions agree (max |difference|).

SysIdentPy reorders ``model_code`` into its regressor-space order but not ``theta``; a
model given in another order is simulated with mismatched coefficients, silently. We
hand it the coefficients in its order (see ``sysidentpy_simulator``).

Run: ``/work/venv/bin/python bench/bench_free_run.py [--quick]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plugins.narmax.model import Model  # noqa: E402
from plugins.narmax.simulation.prediction import Segments, free_run, one_step  # noqa: E402
from plugins.narmax.terms import parse_term  # noqa: E402


def best_time(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    best, result = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def sysidentpy_code(model: Model, output: str, inputs: list[str]) -> np.ndarray:
    """Our terms in SysIdentPy's encoding: y(k-j) -> 1000 + j, x_i(k-j) -> 1000 (i + 1) + j."""
    rows = []
    width = max(sum(f.power for f in parse_term(t)) for t in model.terms)
    for term in model.terms:
        codes = []
        for f in parse_term(term):
            base = 1000 if f.name == output else 1000 * (inputs.index(f.name) + 2)
            if f.lag == 0 and f.name != output:
                raise ValueError("SysIdentPy's NARMAX codes have no lag-0 inputs")
            codes += [base + f.lag] * f.power
        rows.append(sorted(codes, reverse=True) + [0] * (width - len(codes)))
    return np.array(rows)


def sysidentpy_simulator(model: Model, output: str, inputs: list[str]):
    """A ``SimulateNARMAX`` and the (code, theta) in the order it simulates them."""
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.simulation import SimulateNARMAX

    code = sysidentpy_code(model, output, inputs)
    width = code.shape[1]
    sim = SimulateNARMAX(basis_function=Polynomial(degree=width), estimate_parameter=False)
    # one tiny call to learn the order SysIdentPy puts the terms in
    probe_n = model.max_lag + 3
    sim.simulate(
        X_test=np.zeros((probe_n, len(inputs))),
        y_test=np.zeros((probe_n, 1)),
        model_code=code,
        theta=np.zeros((len(code), 1)),
    )
    order = [next(i for i, row in enumerate(code) if np.array_equal(row, r)) for r in np.asarray(sim.final_model)]
    return sim, code[order], model.coefficients[order].reshape(-1, 1)


def nonlinear_model() -> Model:
    return Model("y", ("y(k-1)", "y(k-2)^2", "u(k-1)", "u(k-2)"), np.array([-0.605, -0.163, 0.588, -0.240]))


def wide_model(rng: np.random.Generator) -> tuple[Model, list[str]]:
    """20 terms over 11 inputs, lags 1-2, degree 2; small coefficients keep it stable."""
    inputs = [f"u{i}" for i in range(1, 12)]
    terms = ["y(k-1)", "y(k-2)", "y(k-1)*y(k-2)"]
    while len(terms) < 20:
        a, b = rng.choice(inputs, 2)
        la, lb = rng.integers(1, 3, 2)
        t = f"{a}(k-{la})" if rng.random() < 0.4 else f"{a}(k-{la})*{b}(k-{lb})"
        canon = "*".join(sorted(t.split("*")))
        if canon not in terms:
            terms.append(canon)
    coef = np.r_[0.5, -0.2, 0.05, rng.uniform(-0.1, 0.1, len(terms) - 3)]
    return Model("y", tuple(terms), coef), inputs


def series(model: Model, inputs: list[str], n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Inputs and the model's own noise-free output (by our evaluate loop, as ground truth)."""
    data = {u: rng.uniform(-1, 1, n) for u in inputs}
    y = np.zeros(n)
    y[: model.max_lag] = rng.normal(0, 0.1, model.max_lag)
    for k in range(model.max_lag, n):
        y[k] = model.evaluate({(v, j): (y if v == "y" else data[v])[k - j] for v, j in model.regressors})
    return {"y": y, **data}


def case_single(model: Model, inputs: list[str], data: dict, repeat: int, steps_ahead: int | None = None) -> dict:
    sim, code, theta = sysidentpy_simulator(model, "y", inputs)
    x = np.column_stack([data[u] for u in inputs])
    y = data["y"].reshape(-1, 1)
    seg = Segments.from_arrays([data])
    kwargs = {} if steps_ahead is None else {"steps_ahead": steps_ahead}
    t_theirs, theirs = best_time(lambda: sim.simulate(X_test=x, y_test=y, model_code=code, theta=theta, **kwargs), repeat)
    if steps_ahead is None:
        t_ours, ours = best_time(lambda: free_run({"y": model}, seg)["y"][:, 0], repeat)
    else:
        t_ours, ours = best_time(lambda: one_step({"y": model}, seg)["y"][:, 0], repeat)
    lag = model.max_lag
    diff = float(np.max(np.abs(np.asarray(theirs).ravel()[lag:] - ours[lag:])))
    truth = float(np.max(np.abs(ours[lag:] - data["y"][lag:])))
    return {"ours": t_ours, "theirs": t_theirs, "diff": diff, "vs_truth": truth}


def case_episodes(model: Model, n_episodes: int, n: int, repeat: int, rng: np.random.Generator) -> dict:
    sim, code, theta = sysidentpy_simulator(model, "y", ["u"])
    eps = [series(model, ["u"], n, rng) for _ in range(n_episodes)]
    seg = Segments.from_arrays(eps)

    def theirs():
        return np.column_stack(
            [
                np.asarray(
                    sim.simulate(X_test=e["u"].reshape(-1, 1), y_test=e["y"].reshape(-1, 1), model_code=code, theta=theta)
                ).ravel()
                for e in eps
            ]
        )

    t_theirs, yt = best_time(theirs, repeat)
    t_vec, yv = best_time(lambda: free_run({"y": model}, seg, vectorise=True)["y"], repeat)
    t_loop, yl = best_time(lambda: free_run({"y": model}, seg, vectorise=False)["y"], repeat)
    lag = model.max_lag
    diff = float(max(np.max(np.abs(yt[lag:] - yv[lag:])), np.max(np.abs(yt[lag:] - yl[lag:]))))
    return {"theirs": t_theirs, "vectorised": t_vec, "loop": t_loop, "diff": diff}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    repeat = 2 if args.quick else 5
    rng = np.random.default_rng(0)
    warnings.filterwarnings("ignore")

    model = nonlinear_model()
    data = series(model, ["u"], 5000, rng)
    r = case_single(model, ["u"], data, repeat)
    print("free run, 5,000 samples, nonlinear NARX (4 terms)")
    print(f"  sysidentpy {r['theirs'] * 1e3:8.2f} ms   ours {r['ours'] * 1e3:7.2f} ms   "
          f"speed-up {r['theirs'] / r['ours']:6.1f}x (target 10x)   max|diff| {r['diff']:.1e}   "
          f"vs truth {r['vs_truth']:.1e}")

    wide, inputs = wide_model(rng)
    wdata = series(wide, inputs, 5000, rng)
    r = case_single(wide, inputs, wdata, repeat)
    print("free run, 5,000 samples, 11 inputs, lags 2, degree 2 (20 terms)")
    print(f"  sysidentpy {r['theirs'] * 1e3:8.2f} ms   ours {r['ours'] * 1e3:7.2f} ms   "
          f"speed-up {r['theirs'] / r['ours']:6.1f}x   max|diff| {r['diff']:.1e}")

    r = case_episodes(model, 60, 100, repeat, rng)
    print("free run, 60 episodes x 100 samples (reset per episode)")
    print(f"  sysidentpy {r['theirs'] * 1e3:8.2f} ms   ours vectorised {r['vectorised'] * 1e3:6.2f} ms "
          f"({r['theirs'] / r['vectorised']:5.1f}x)   ours loop {r['loop'] * 1e3:6.2f} ms "
          f"({r['theirs'] / r['loop']:5.1f}x)   max|diff| {r['diff']:.1e}")

    r = case_single(model, ["u"], data, repeat, steps_ahead=1)
    print("one-step-ahead prediction, 5,000 samples")
    print(f"  sysidentpy {r['theirs'] * 1e3:8.2f} ms   ours {r['ours'] * 1e3:7.2f} ms   "
          f"speed-up {r['theirs'] / r['ours']:6.1f}x   max|diff| {r['diff']:.1e}")


if __name__ == "__main__":
    main()
