"""Figures: V-dot slices at the chosen value (like the paper's Figure 13) and the sweep.

Drawn for speed (each figure was over a second, most of it layout and TeX-like tick labels):
fixed margins instead of ``tight_layout`` (which draws every label twice to measure it),
plain-text tick labels on the symlog axis instead of mathtext ``10^k`` (parsing them was
half of the drawing time), the slices as images (``imshow``) instead of quad meshes, at most
4 major ticks per axis (each tick costs milliseconds to build and draw), PNG zlib level 3.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator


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
        extent = (*np.degrees(bounds[2]), *np.degrees(bounds[1]))  # a regular grid: an image, centred on its points
        mesh = ax.imshow(z, cmap="coolwarm", vmin=-lim, vmax=lim, origin="lower", aspect="auto",
                         extent=_pixel_extent(extent, z.shape), interpolation="nearest")
        if np.nanmin(z) < 0 < np.nanmax(z):
            ax.contour(np.degrees(be), np.degrees(al), z, levels=[0.0], colors="k", linewidths=0.8)
        ax.xaxis.set_major_locator(MaxNLocator(4))  # fewer ticks: each costs a few ms to build and draw
        ax.yaxis.set_major_locator(MaxNLocator(4))
        ax.set_title(f"d = {d:g} m", y=1.0)  # a fixed place: matplotlib measured every tick label to find it
        ax.set_xlabel("beta (deg)")
        ax.set_ylabel("alpha (deg)")
        fig.colorbar(mesh, ax=ax, label="dV/dt", ticks=MaxNLocator(4))
    fig.suptitle(title)
    fig.subplots_adjust(left=0.05, right=0.97, bottom=0.14, top=0.85, wspace=0.35)
    fig.savefig(path, dpi=90, pil_kwargs={"compress_level": 3})  # zlib level 3, not PIL's 6: faster, files slightly larger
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
    ax2.yaxis.set_major_formatter(FuncFormatter(lambda y, _: f"{y:g}"))  # plain text, no mathtext
    ax2.set_xlabel(name)
    ax2.set_ylabel("max dV/dt on the grid")
    for ax in (ax1, ax2):
        ax.xaxis.set_major_locator(MaxNLocator(5))  # 0, 5, 10, ... rather than 11 ticks every 2.5
        if chosen is not None:
            ax.axvline(chosen, color="g", lw=0.8, ls="--", label=f"chosen {name} = {chosen:g}")
    ax1.yaxis.set_major_locator(MaxNLocator(5))
    ax2.legend(fontsize=8)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.14, top=0.95, wspace=0.28)
    fig.savefig(path, dpi=90, pil_kwargs={"compress_level": 3})  # zlib level 3, not PIL's 6: faster, files slightly larger
    return path


def _pixel_extent(extent: tuple[float, float, float, float], shape: tuple[int, int]) -> tuple[float, ...]:
    """Image extent (x0, x1, y0, y1) with each pixel centred on its grid point, as ``shading="auto"`` did."""
    x0, x1, y0, y1 = extent
    hx, hy = (x1 - x0) / (2 * max(shape[1] - 1, 1)), (y1 - y0) / (2 * max(shape[0] - 1, 1))
    return (x0 - hx, x1 + hx, y0 - hy, y1 + hy)
