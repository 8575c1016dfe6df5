"""Figures: V-dot slices at the chosen value (like the paper's Figure 13) and the sweep."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def _figure(**kw) -> Figure:
    """A figure of matplotlib's object API: no pyplot global state, safe when stages run in threads."""
    fig = Figure(**kw)
    FigureCanvasAgg(fig)
    return fig


def plot_vdot_slices(
    vdot_on: callable, bounds: np.ndarray, d_values: list[float], title: str, path: Path, n: int = 121
) -> Path:
    """V-dot over (alpha, beta) in degrees at a few distances d; red contour where V-dot = 0.

    ``vdot_on(d, alpha, beta)`` takes flat arrays (radians) and returns V-dot.
    """
    al = np.linspace(*bounds[1], n)
    be = np.linspace(*bounds[2], n)
    a2, b2 = np.meshgrid(al, be, indexing="ij")
    fig = _figure(figsize=(4.2 * len(d_values), 3.8))
    axes = fig.subplots(1, len(d_values), squeeze=False)
    for ax, d in zip(axes[0], d_values, strict=True):
        z = np.asarray(vdot_on(np.full(a2.size, d), a2.ravel(), b2.ravel())).reshape(a2.shape)
        lim = float(np.nanmax(np.abs(z))) or 1.0
        mesh = ax.pcolormesh(np.degrees(be), np.degrees(al), z, cmap="coolwarm", vmin=-lim, vmax=lim, shading="auto")
        if np.nanmin(z) < 0 < np.nanmax(z):
            ax.contour(np.degrees(be), np.degrees(al), z, levels=[0.0], colors="k", linewidths=0.8)
        ax.set_title(f"d = {d:g} m")
        ax.set_xlabel("beta (deg)")
        ax.set_ylabel("alpha (deg)")
        fig.colorbar(mesh, ax=ax, label="dV/dt")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    return path


def plot_sweep(sweep: pl.DataFrame, name: str, chosen: float | None, tol: float, path: Path) -> Path:
    """Violation fraction and max V-dot against the swept parameter."""
    x = sweep[name].to_numpy()
    fig = _figure(figsize=(10, 3.8))
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(x, sweep["fraction"].to_numpy(), "o-", ms=3)
    ax1.set_xlabel(name)
    ax1.set_ylabel("fraction of grid points with dV/dt > tol")
    ax2.plot(x, sweep["max_vdot"].to_numpy(), "o-", ms=3)
    ax2.axhline(tol, color="r", lw=0.8, label=f"tol = {tol:g}")
    ax2.set_yscale("symlog", linthresh=1e-6)
    ax2.set_xlabel(name)
    ax2.set_ylabel("max dV/dt on the grid")
    for ax in (ax1, ax2):
        if chosen is not None:
            ax.axvline(chosen, color="g", lw=0.8, ls="--", label=f"chosen {name} = {chosen:g}")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    return path
