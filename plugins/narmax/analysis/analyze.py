"""``narmax.analyze``'s result: the linearised model's tables and the step responses, in one call.

The operating point's inputs default to their training means (the model's recorded domain),
else 0; each step to a tenth of the input's training range, else 1. Outputs named in the
operating point start the equilibrium search (:func:`plugins.narmax.analysis.linear.equilibrium`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from plugins.narmax.analysis.linear import (
    Linearised,
    linearise,
    poles,
    static_gains,
    training_levels,
    variables,
)
from plugins.narmax.analysis.step import step_length, step_response
from plugins.narmax.model import Model

POLE_SCHEMA = {"output": pl.String, "real": pl.Float64, "imag": pl.Float64, "magnitude": pl.Float64,
               "time_constant": pl.Float64, "natural_frequency": pl.Float64, "damping": pl.Float64,
               "stable": pl.Boolean}
GAIN_SCHEMA = {"output": pl.String, "input": pl.String, "static_gain": pl.Float64, "output_level": pl.Float64,
               "input_level": pl.Float64}


@dataclass(frozen=True)
class Analysis:
    """Tables of ``narmax.analyze`` and what it reports as metrics and warnings."""

    poles: pl.DataFrame
    gains: pl.DataFrame
    step: pl.DataFrame
    metrics: dict[str, float | bool] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def gain_map(self) -> dict[tuple[str, str], float]:
        return {(o, i): g for o, i, g in self.gains.select("output", "input", "static_gain").iter_rows()}


def _point(models: Mapping[str, Model], operating_point: Mapping[str, float],
           step: Mapping[str, float]) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """The inputs' levels, the outputs' start and each input's step size (see the module docstring)."""
    outputs, inputs = variables(models)
    unknown = sorted(set(operating_point) - set(outputs) - set(inputs))
    unknown += sorted(set(step) - set(inputs))
    if unknown:
        raise ValueError(f"{', '.join(unknown)} not a variable of the models; inputs: {', '.join(inputs)}, "
                         f"outputs: {', '.join(outputs)}")
    levels = training_levels(models)
    u0 = {n: float(operating_point.get(n, levels.get(n, (0.0, 0.0))[0])) for n in inputs}
    start = {o: float(operating_point.get(o, levels.get(o, (0.0, 0.0))[0])) for o in outputs}
    h = {n: float(step.get(n) or (0.1 * levels[n][1] if levels.get(n, (0, 0))[1] > 0 else 1.0)) for n in inputs}
    return u0, start, h


def _pole_table(lin: Linearised, dt: float | None) -> pl.DataFrame:
    rows = [{"output": p.output, "real": p.z.real, "imag": p.z.imag, "magnitude": abs(p.z),
             "time_constant": p.time_constant, "natural_frequency": p.natural_frequency, "damping": p.damping,
             "stable": p.stable} for p in poles(lin, dt)]
    return pl.DataFrame(rows, schema=POLE_SCHEMA)


def analyze(models: Mapping[str, Model], operating_point: Mapping[str, float], step: Mapping[str, float],
            steps: int, sample_time: float | None) -> Analysis:
    """Linearise at the operating point; poles, gains, stability, step responses (``steps`` 0: automatic)."""
    u0, start, h = _point(models, operating_point, step)
    lin = linearise(models, u0, start)
    pole_df = _pole_table(lin, sample_time)
    G = static_gains(lin)
    gains = pl.DataFrame([{"output": o, "input": n, "static_gain": float(G[i, j]), "output_level": float(lin.y0[i]),
                           "input_level": float(lin.u0[j])} for i, o in enumerate(lin.outputs)
                          for j, n in enumerate(lin.inputs)], schema=GAIN_SCHEMA)
    n = steps or step_length(pole_df["time_constant"].to_list(), sample_time)
    response = step_response(models, dict(zip(lin.outputs, lin.y0.tolist(), strict=True)), u0, h, n, sample_time)
    stable = bool(pole_df["stable"].all())
    metrics: dict[str, float | bool] = {"stable": stable,
                                        "spectral_radius": float(pole_df["magnitude"].max() or 0.0)}
    for o in lin.outputs:
        own = pole_df.filter(pl.col("output") == o)
        if own.height:
            metrics[f"{o}.time_constant"] = own["time_constant"][0]
            metrics[f"{o}.damping"] = own["damping"][0]
    for o, n_, g, *_ in gains.iter_rows():
        metrics[f"{o}.{n_}.static_gain"] = g
    notes = [] if stable else [f"the model linearised at {u0} is unstable: its largest pole has magnitude "
                               f"{metrics['spectral_radius']:.4g} >= 1 (the step response grows)"]
    if not np.isfinite(G).all():
        notes.append("a pole at 1 (an integrator): the static gain is infinite or undefined")
    return Analysis(pole_df, gains, response, metrics, notes)
