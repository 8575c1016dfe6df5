"""The step-response figure: one panel per output and input, the static gain dashed."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import polars as pl

DPI = 110


def plot_step(response: pl.DataFrame, gains: Mapping[tuple[str, str], float], path: Path, *,
              time_unit: str = "s", title: str | None = None) -> Path:
    """Draw :func:`plugins.narmax.analysis.step.step_response`'s table to a PNG; ``gains[(output, input)]``."""
    from matplotlib.backends.backend_agg import (
        FigureCanvasAgg,  # imported when drawing: light start-up
    )
    from matplotlib.figure import Figure

    outputs = response["output"].unique(maintain_order=True).to_list()
    inputs = response["input"].unique(maintain_order=True).to_list()
    fig = Figure(figsize=(3.6 * max(1, len(inputs)), 2.4 * max(1, len(outputs))), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(max(1, len(outputs)), max(1, len(inputs)), squeeze=False)
    for i, out in enumerate(outputs):
        for j, name in enumerate(inputs):
            ax = axes[i, j]
            part = response.filter((pl.col("output") == out) & (pl.col("input") == name))
            ax.plot(part["t"].to_numpy(), part["response"].to_numpy(), "-", color="tab:blue", lw=1.2,
                    label="step response")
            gain = gains.get((out, name))
            if gain is not None:
                ax.axhline(gain, ls="--", color="0.4", lw=0.8, label=f"static gain {gain:.4g}")
            ax.set_title(f"{name} -> {out}", fontsize="small")
            ax.legend(loc="lower right", fontsize="x-small")
            if i == len(outputs) - 1:
                ax.set_xlabel(f"time ({time_unit})")
            if j == 0:
                ax.set_ylabel("response per unit step")
    if title:
        fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path
