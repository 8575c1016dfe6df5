"""The simulated Hokuyo URG laser: vectorised ray casting against wall segments.

Geometry follows docs/conventions.md (REP 117): 682 beams, ``angle_increment
= 2*pi/1024``, beam 0 the rightmost at ``angle_min = -(681/2)*increment``,
``angle_max = angle_min + 681*increment``, ``range_max = 4.0`` m; a beam
without a return within ``range_max`` reads ``+inf``. The laser sits at the
robot centre (``base_link -> laser`` is a pure height offset), so its bearings
are the robot's.

Any other scanner is a :class:`LaserSpec` too: :meth:`LaserSpec.from_fov`
builds one from a beam count and field of view (1,081 beams over 270 degrees,
720 over 360 degrees, ...), and ``rate_hz`` says how often it publishes
(see ``plugins/scitos/episode.py`` for how the controller reads it).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from plugins.errors import InputError


@dataclass(frozen=True)
class LaserSpec:
    """Beam geometry and noise of the scanner."""

    n_beams: int = 682
    # LaserScan carries its angles as float32: the beams are where the published values put
    # them, so a controller and a reader of the log compute identical features from a scan
    angle_increment: float = float(np.float32(2.0 * np.pi / 1024.0))
    range_min: float = 0.02
    range_max: float = 4.0
    noise: float = 0.01  # Gaussian range noise sigma (m)
    # scans per second; None: one scan per control tick, taken at the tick (the paper's logs)
    rate_hz: float | None = None
    # range resolution of the driver's output (m, e.g. 0.001: millimetres); None: not rounded
    resolution: float | None = None

    @classmethod
    def from_fov(cls, beams: int, fov_deg: float, **kwargs: float | None) -> LaserSpec:
        """A scanner of ``beams`` beams spread evenly over ``fov_deg`` degrees, centred ahead.

        Below 360 degrees the first and last beams are ``fov_deg`` apart
        (``increment = fov / (beams - 1)``, REP 117's ``angle_max - angle_min``);
        a full circle has no repeated beam (``increment = 360 / beams``: beam 0
        and the last beam half an increment either side of straight behind). The increment is rounded to float32 as a LaserScan
        carries it. The Hokuyo default is ``from_fov(682, 681 * 360 / 1024)``.
        """
        if beams < 2 or not 0 < fov_deg <= 360:
            raise InputError(f"need beams >= 2 and 0 < fov_deg <= 360. Got {beams}, {fov_deg}")
        gaps = beams if fov_deg == 360 else beams - 1
        increment = float(np.float32(np.radians(fov_deg) / gaps))
        return cls(n_beams=beams, angle_increment=increment, **kwargs)

    @property
    def angle_min(self) -> float:
        return float(np.float32(-0.5 * (self.n_beams - 1) * self.angle_increment))

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.n_beams - 1) * self.angle_increment

    @functools.cached_property
    def angles(self) -> np.ndarray:
        """Beam bearings in the laser frame, shape (n_beams,), read-only (computed once)."""
        angles = self.angle_min + self.angle_increment * np.arange(self.n_beams)
        angles.flags.writeable = False
        return angles


def cast_rays(
    segments: np.ndarray, x: float, y: float, theta: float, angles: np.ndarray
) -> np.ndarray:
    """Exact distance along each beam to the nearest wall segment.

    All beams are intersected with all segments at once (no loop per beam):
    for the ray ``o + t*u`` and the segment ``p + s*e`` (``0 <= s <= 1``),
    ``t = cross(p - o, e) / cross(u, e)`` and ``s = cross(p - o, u) / cross(u, e)``.
    A beam parallel to a segment (``cross(u, e) = 0``) gets an infinite or NaN
    ``t``/``s`` and no hit. The arrays are laid out (segment, beam), so every
    operation runs along contiguous rows of beams: twice as fast as
    (beam, segment) for the few segments of a door scenario.

    Parameters
    ----------
    segments : np.ndarray, shape (m, 4)
        Wall segments ``[x1, y1, x2, y2]`` in the world frame.
    x, y, theta : float
        Sensor pose in the world frame.
    angles : np.ndarray, shape (n_beams,)
        Beam bearings relative to the heading.

    Returns
    -------
    np.ndarray, shape (n_beams,)
        Distance to the first hit, ``+inf`` where a beam hits nothing.
    """
    a = theta + angles
    ux, uy = np.cos(a), np.sin(a)  # (B,)
    px, py = (segments[:, 0] - x)[:, None], (segments[:, 1] - y)[:, None]  # (m, 1)
    ex = (segments[:, 2] - segments[:, 0])[:, None]
    ey = (segments[:, 3] - segments[:, 1])[:, None]
    den = ux * ey - uy * ex  # (m, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = (px * ey - py * ex) * inv
        s = (px * uy - py * ux) * inv
    t[~((t > 0) & (s >= 0) & (s <= 1))] = np.inf  # NaN fails every comparison
    return t.min(axis=0)


def scan(
    segments: np.ndarray,
    pose: tuple[float, float, float],
    spec: LaserSpec,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """One noisy scan as the driver publishes it, shape (n_beams,) float32-exact float64.

    Gaussian noise (sigma ``spec.noise``) is added to returns; a return whose
    true distance is beyond ``range_max`` is ``+inf``; noisy ranges are kept
    within ``[range_min, range_max]`` as a real driver reports them, rounded
    to ``spec.resolution`` when it has one.
    """
    true = cast_rays(segments, pose[0], pose[1], pose[2], spec.angles)
    returns = true <= spec.range_max  # inf (no hit) compares False
    out = np.where(returns, true, np.inf)
    if rng is not None and spec.noise > 0:
        idx = np.flatnonzero(returns)
        noisy = true[idx] + rng.normal(0.0, spec.noise, size=idx.size)
        out[idx] = np.minimum(np.maximum(noisy, spec.range_min), spec.range_max)
    if spec.resolution:  # a driver reporting whole millimetres, say (inf stays inf)
        out = np.round(out / spec.resolution) * spec.resolution
    # rounded to float32 once, so what the controller sees is exactly what the log holds
    return out.astype(np.float32).astype(np.float64)


def cast_rays_batch(
    segments: np.ndarray, x: np.ndarray, y: np.ndarray, theta: np.ndarray, angles: np.ndarray
) -> np.ndarray:
    """:func:`cast_rays` for ``n`` sensor poses at once, shape (n, n_beams).

    The same element-wise operations in the same order, laid out (pose,
    segment, beam): each row is bit for bit what :func:`cast_rays` returns for
    that pose (IEEE arithmetic and ``min`` do not depend on the layout), so a
    batch of robots sees exactly what each robot would alone.
    """
    a = np.asarray(theta, dtype=np.float64)[:, None] + angles  # (n, B)
    ux, uy = np.cos(a)[:, None, :], np.sin(a)[:, None, :]  # (n, 1, B)
    px = (segments[:, 0][None, :] - np.asarray(x, dtype=np.float64)[:, None])[:, :, None]  # (n, m, 1)
    py = (segments[:, 1][None, :] - np.asarray(y, dtype=np.float64)[:, None])[:, :, None]
    ex = (segments[:, 2] - segments[:, 0])[None, :, None]  # (1, m, 1)
    ey = (segments[:, 3] - segments[:, 1])[None, :, None]
    den = ux * ey - uy * ex  # (n, m, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = (px * ey - py * ex) * inv
        s = (px * uy - py * ux) * inv
    t[~((t > 0) & (s >= 0) & (s <= 1))] = np.inf
    return t.min(axis=1)


def scan_batch(
    segments: np.ndarray, poses: np.ndarray, spec: LaserSpec, rngs: list[np.random.Generator | None]
) -> np.ndarray:
    """:func:`scan` for ``n`` poses (``(n, 3)``), each row's noise from its own generator ``rngs[i]``.

    Row ``i`` draws from ``rngs[i]`` exactly what :func:`scan` draws for that
    pose, so every robot's noise stream advances as in a run of its own.
    """
    true = cast_rays_batch(segments, poses[:, 0], poses[:, 1], poses[:, 2], spec.angles)
    returns = true <= spec.range_max
    out = np.where(returns, true, np.inf)
    if spec.noise > 0:
        for i, rng in enumerate(rngs):
            if rng is None:
                continue
            idx = np.flatnonzero(returns[i])
            noisy = true[i, idx] + rng.normal(0.0, spec.noise, size=idx.size)
            out[i, idx] = np.minimum(np.maximum(noisy, spec.range_min), spec.range_max)
    if spec.resolution:
        out = np.round(out / spec.resolution) * spec.resolution
    return out.astype(np.float32).astype(np.float64)
