"""The step response of a model set from an equilibrium: each input stepped on its own.

The model set is simulated as it is (nonlinear terms included), not its linearisation: before
step 0 every variable rests at the operating point (``y*``, ``u*``); from step 0 on one input is
held at ``u*_r + h_r``. The response is reported per unit of the step, ``(y(k) - y0(k)) / h_r``,
``y0`` being the same run without the step (the rest state in the model's own arithmetic, so an
input that does not act reads exactly 0, not the round-off of the equilibrium search); its
final value is the static gain for a small step, and a linear model's response does not depend
on ``h_r``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import polars as pl

from plugins.narmax.export import evaluation_order
from plugins.narmax.model import Model

SCHEMA = {"input": pl.String, "output": pl.String, "k": pl.Int64, "t": pl.Float64, "response": pl.Float64}


def step_length(time_constants: Sequence[float | None], sample_time: float | None, *, low: int = 20,
                high: int = 10_000) -> int:
    """Steps to simulate: five of the slowest finite time constants, within [low, high]."""
    dt = sample_time or 1.0
    finite = [t for t in time_constants if t is not None and np.isfinite(t)]  # a pole at 0 settles in a step
    return int(np.clip(np.ceil(5 * max(finite, default=0.0) / dt), low, high))


def _run(models: Mapping[str, Model], level: Mapping[str, float], name: str, h: float, n: int) -> dict[str, np.ndarray]:
    """Each output over ``n`` steps, everything at ``level`` before step 0 and ``name`` at ``level + h`` from it."""
    order = evaluation_order(models)
    depth = max([lag for m in models.values() for _, lag in m.regressors], default=0)
    hist = {v: [float(x)] * (depth + n) for v, x in level.items()}  # index depth + k is step k
    for k in range(n):
        hist[name][depth + k] = level[name] + h
    for k in range(n):
        for out in order:
            m = models[out]
            hist[out][depth + k] = float(m.evaluate({(v, lag): hist[v][depth + k - lag] for v, lag in m.regressors}))
    return {out: np.asarray(hist[out][depth:], float) for out in models}


def step_response(models: Mapping[str, Model], y0: Mapping[str, float], u0: Mapping[str, float],
                  steps: Mapping[str, float], n: int, sample_time: float | None = None) -> pl.DataFrame:
    """Per input of ``steps`` (name -> step size ``h``) and output, the response per unit step over ``n`` steps."""
    models = {o: m.process() for o, m in models.items()}
    level = {**{o: float(y0[o]) for o in models}, **{k: float(v) for k, v in u0.items()}}
    dt = sample_time or 1.0
    rows: list[pl.DataFrame] = []
    for name, h in steps.items():
        base, stepped = _run(models, level, name, 0.0, n), _run(models, level, name, h, n)
        for out in models:
            rows.append(pl.DataFrame({"input": name, "output": out, "k": np.arange(n), "t": dt * np.arange(n),
                                      "response": (stepped[out] - base[out]) / h}, schema=SCHEMA))
    return pl.concat(rows) if rows else pl.DataFrame(schema=SCHEMA)
