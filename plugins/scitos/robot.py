"""The Scitos G5 base: a 0.60 m disc with unicycle kinematics and velocity/acceleration limits.

Between two control ticks the commanded ``(v, omega)`` is approached at the
acceleration limits in ``substeps`` equal sub-steps; within a sub-step the
velocities are constant and the pose follows the exact circular arc, so the
integration has no discretisation error beyond the piecewise-constant
velocity profile of the motor controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RobotSpec:
    """Size and limits of the base (SI units)."""

    radius: float = 0.30
    v_max: float = 0.6  # m/s
    v_min: float = 0.0  # m/s: the controllers never reverse
    omega_max: float = 1.5  # rad/s
    accel_max: float = 1.0  # m/s^2
    alpha_max: float = 3.0  # rad/s^2 (angular acceleration)


def arc(
    x: np.ndarray | float,
    y: np.ndarray | float,
    theta: np.ndarray | float,
    v: np.ndarray | float,
    omega: np.ndarray | float,
    dt: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact pose after moving at constant ``(v, omega)`` for ``dt``.

    The chord of the arc has length ``v*dt*sinc(omega*dt/2)`` and points
    along the mean heading ``theta + omega*dt/2``; this form is exact for
    every ``omega`` including 0 (straight line), with no division by
    ``omega``.

    Returns
    -------
    x, y, theta : np.ndarray
        The new pose (theta not wrapped).
    """
    dtheta = np.asarray(omega) * dt
    chord = np.asarray(v) * dt * np.sinc(dtheta / (2.0 * np.pi))  # np.sinc(x) = sin(pi x)/(pi x)
    mid = np.asarray(theta) + 0.5 * dtheta
    return x + chord * np.cos(mid), y + chord * np.sin(mid), theta + dtheta


def limit_command(v_cmd: float, omega_cmd: float, spec: RobotSpec) -> tuple[float, float]:
    """Clip a command to the velocity limits (NaN commands become a stop)."""
    v = 0.0 if not np.isfinite(v_cmd) else min(max(v_cmd, spec.v_min), spec.v_max)
    w = 0.0 if not np.isfinite(omega_cmd) else min(max(omega_cmd, -spec.omega_max), spec.omega_max)
    return v, w


def step(
    pose: tuple[float, float, float],
    vel: tuple[float, float],
    cmd: tuple[float, float],
    dt: float,
    spec: RobotSpec,
    substeps: int = 5,
) -> tuple[np.ndarray, tuple[float, float]]:
    """Advance one control tick.

    Parameters
    ----------
    pose : (x, y, theta)
    vel : (v, omega)
        Velocities at the start of the tick.
    cmd : (v, omega)
        The (already limited) command in force during the tick.

    Returns
    -------
    poses : np.ndarray, shape (substeps + 1, 3)
        The pose at the start and after each sub-step (for collision checks
        along the path); the last row is the pose at the end of the tick.
    vel : (v, omega)
        Velocities at the end of the tick.
    """
    h = dt / substeps
    dv_max, dw_max = spec.accel_max * h, spec.alpha_max * h
    v, w = vel
    x, y, th = pose
    out = [pose]
    for _ in range(substeps):
        v += min(max(cmd[0] - v, -dv_max), dv_max)
        w += min(max(cmd[1] - w, -dw_max), dw_max)
        # the scalar form of ``arc`` (math is ~10x faster than numpy on floats)
        dth = w * h
        half = 0.5 * dth
        chord = v * h * (math.sin(half) / half if half != 0.0 else 1.0)
        x += chord * math.cos(th + half)
        y += chord * math.sin(th + half)
        th += dth
        out.append((x, y, th))
    return np.array(out), (v, w)


def pose_within_tick(
    poses: np.ndarray,
    vel: tuple[float, float],
    cmd: tuple[float, float],
    dt: float,
    spec: RobotSpec,
    tau: float,
) -> tuple[float, float, float]:
    """The pose ``tau`` seconds (``0 <= tau <= dt``) into a tick that :func:`step` simulated.

    ``poses`` is what :func:`step` returned for the tick (its sub-step
    poses), ``vel`` the velocities at the tick's start and ``cmd`` its
    command: the velocity ramp is replayed to the sub-step holding ``tau``,
    and the pose follows that sub-step's exact arc for the remaining time.
    A laser publishing between control ticks is cast from these poses.
    """
    substeps = poses.shape[0] - 1
    h = dt / substeps
    i = min(int(tau // h), substeps)
    if i == substeps:
        x, y, th = poses[-1]
        return float(x), float(y), float(th)
    dv_max, dw_max = spec.accel_max * h, spec.alpha_max * h
    v, w = vel
    for _ in range(i + 1):  # the velocities of sub-step i, as step() computed them
        v += min(max(cmd[0] - v, -dv_max), dv_max)
        w += min(max(cmd[1] - w, -dw_max), dw_max)
    x, y, th = arc(*poses[i], v, w, tau - i * h)
    return float(x), float(y), float(th)


def clearance(segments: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance from points to the nearest wall segment.

    Parameters
    ----------
    segments : np.ndarray, shape (m, 4)
    x, y : np.ndarray, shape (n,)

    Returns
    -------
    np.ndarray, shape (n,)
    """
    x = np.asarray(x, dtype=np.float64)[:, None]  # (n, 1)
    y = np.asarray(y, dtype=np.float64)[:, None]
    ax, ay = segments[:, 0], segments[:, 1]  # (m,)
    ex, ey = segments[:, 2] - ax, segments[:, 3] - ay
    px, py = x - ax, y - ay  # (n, m)
    t = np.minimum(np.maximum((px * ex + py * ey) / (ex * ex + ey * ey), 0.0), 1.0)
    dx, dy = px - t * ex, py - t * ey
    return np.sqrt((dx * dx + dy * dy).min(axis=1))
