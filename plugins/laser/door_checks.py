"""Checks on laser scans and door features: door jumps between scans, beams below a scan's range_min.

A door that a robot drives towards moves smoothly in its scans: between two
consecutive scans its distance ``d`` changes by about ``v * dt`` (a few cm).
On logs of a robot driving around a room the detector finds a "door" in
whatever gap the walls leave, and ``d`` jumps from one opening to another.
The rule: a *step* is a pair of consecutive rows of one episode that both
have a detection; it is a *jump* when the door moves by more than a stated
distance. When both rows have the robot's pose (``x, y, theta``: odometry or
``/tf`` in the bag), the door's centre is placed in the world frame,
``(x + d cos(theta - alpha), y + d sin(theta - alpha))`` (``docs/conventions.md``:
the centre is at bearing ``-alpha`` from the heading), and the step is a jump
when that point moves by more than the distance: a robot driving around a room
sees "doors" in different walls at similar distances, which ``d`` alone cannot
tell apart (issue 31). Without a pose, the step is a jump when ``|d_k - d_(k-1)|``
exceeds the distance. The stage warns when jumps exceed a stated share of the steps. The
engine slices door.features' input by whole episodes, so the ``door_steps``
and ``door_jumps`` metrics of the slices add up to those of the whole table.
"""

from __future__ import annotations

import numpy as np
import polars as pl


def door_jumps(d: np.ndarray, detected: np.ndarray, episode: pl.Series | None, max_jump: float,
               alpha: np.ndarray | None = None, pose: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
               ) -> tuple[int, int]:
    """``(steps, jumps)`` of a table's rows in order (see the module docstring).

    ``alpha`` and ``pose`` (``x, y, theta`` per row, NaN where unknown) place the door in the
    world frame; steps whose two rows both have them are judged there, the others by ``d``.
    """
    if len(d) < 2:
        return 0, 0
    same = np.ones(len(d) - 1, dtype=bool)
    if episode is not None:
        e = episode.to_numpy()
        same = e[1:] == e[:-1]
    step = same & detected[1:] & detected[:-1]
    with np.errstate(invalid="ignore"):
        moved = np.abs(np.diff(d))
        if alpha is not None and pose is not None:
            x, y, theta = (np.asarray(v, dtype=np.float64) for v in pose)
            cx, cy = x + d * np.cos(theta - alpha), y + d * np.sin(theta - alpha)
            world = np.hypot(np.diff(cx), np.diff(cy))
            moved = np.where(np.isfinite(world), world, moved)
        jump = step & (moved > max_jump)
    return int(step.sum()), int(jump.sum())


def pose_columns(df: pl.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(x, y, theta)`` of a scans table as float arrays (NaN where null); None without all three columns."""
    if not {"x", "y", "theta"} <= set(df.columns):
        return None
    return tuple(df[c].cast(pl.Float64).fill_null(np.nan).to_numpy() for c in ("x", "y", "theta"))


def range_min_groups(df: pl.DataFrame, idx: np.ndarray, floor: float) -> list[tuple[float, np.ndarray]]:
    """Rows ``idx`` grouped by their scan's ``range_min`` (at least ``floor``): beams below it are no returns.

    A table without a ``range_min`` column (CSV logs, older caches) is one group at ``floor``.
    """
    if "range_min" not in df.columns:
        return [(floor, idx)]
    r = df["range_min"].cast(pl.Float64).fill_null(0.0).fill_nan(0.0).to_numpy()[idx]
    r = np.maximum(r, floor)
    return [(float(v), idx[r == v]) for v in np.unique(r)]


def below_range_min_as_no_return(df: pl.DataFrame, ranges: np.ndarray) -> np.ndarray:
    """``ranges`` (rows of ``df``) with beams below their scan's ``range_min`` column set to +inf.

    REP 117: a reading below ``range_min`` is not a distance (too close, or a driver's
    placeholder), so it is coded as no return. Tables without the column are returned as
    they are.
    """
    if "range_min" not in df.columns:
        return ranges
    rmin = df["range_min"].cast(pl.Float64).fill_null(0.0).fill_nan(0.0).to_numpy()
    below = ranges < rmin[:, None]
    return np.where(below, np.float32(np.inf), ranges) if below.any() else ranges
