"""Many door traversal episodes advanced together: the batched form of :func:`~plugins.scitos.episode.run_episode`.

The episodes of one ``scitos.simulate`` stage share a world, a laser, a base and a
controller; only their starts, noise streams and excitations differ. So at each tick
the scans of all robots still running are cast at once
(:func:`~plugins.scitos.laser.scan_batch`), their controllers are evaluated once
(:class:`~plugins.scitos.batch_controller.BatchController`) and their sub-step paths
are checked against the walls at once; an episode that ends drops out of the batch.
The cheap per-robot parts (noise, limits, kinematics, door crossings) run per robot
with the scalar code of :mod:`plugins.scitos.episode`.

Every robot draws from its own generator in the order :func:`run_episode` does (scan,
command noise, scans published during the tick), and every batched operation works
row by row with the same arithmetic, so each episode's log is bit for bit the log of
:func:`run_episode` for it (``tests/plugins/scitos/test_episode_batch.py`` compares
every array and the MCAP bytes of whole stages). :func:`run_episode` stays the reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plugins.laser.door import ground_truth_features
from plugins.scitos.batch_controller import BatchCommand, BatchController
from plugins.scitos.controllers import ModelController
from plugins.scitos.episode import (
    EpisodeLog,
    EpisodeSettings,
    ScanStream,
    Ticks,
    cross_doors,
    passed_doors,
)
from plugins.scitos.laser import LaserSpec, scan_batch
from plugins.scitos.robot import RobotSpec, clearance, limit_command, step
from plugins.scitos.world import World


@dataclass
class _Robot:
    """One episode's state while it runs."""

    start: np.ndarray
    rng: np.random.Generator
    excitation: np.ndarray | None
    stream: ScanStream | None
    pose: tuple[float, float, float]
    vel: tuple[float, float] = (0.0, 0.0)
    next_door: int = 0
    outcome: str = "timeout"
    ticks: Ticks = field(default_factory=Ticks)
    path: list = field(default_factory=list)
    deviations: list[float] = field(default_factory=list)
    signed: list[float] = field(default_factory=list)


class _Row:
    """The per-robot view of a :class:`BatchCommand` that :meth:`Ticks.record` reads."""

    __slots__ = ("v", "omega", "features", "detected", "outside", "domain_distance")

    def __init__(self, c: BatchCommand, j: int):
        self.v, self.omega = float(c.v[j]), float(c.omega[j])
        d, a, b = (float(x) for x in c.features[j])
        self.features = {"d": d, "alpha": a, "beta": b}
        self.detected = bool(c.detected[j])
        self.outside = None if np.isnan(c.outside[j]) else bool(c.outside[j])
        self.domain_distance = None if np.isnan(c.distance[j]) else float(c.distance[j])


def _applied(row: _Row, r: _Robot, k: int, robot: RobotSpec, settings: EpisodeSettings) -> tuple[float, float]:
    """``episode._command``'s noise, excitation and limits for one robot."""
    v, w = row.v, row.omega
    if settings.command_noise != (0.0, 0.0):
        v += r.rng.normal(0.0, settings.command_noise[0])
        w += r.rng.normal(0.0, settings.command_noise[1])
    if r.excitation is not None:
        v += float(r.excitation[k, 0])
        w += float(r.excitation[k, 1])
    return limit_command(v, w, robot)


def _truth(world: World, robots: list[_Robot]) -> np.ndarray:
    """Ground-truth (d, alpha, beta) of each robot to its next door, ``(m, 3)``."""
    doors = world.doors
    out = np.empty((len(robots), 3))
    which = np.array([min(r.next_door, len(doors) - 1) for r in robots])
    poses = np.array([r.pose for r in robots]).reshape(-1, 3)
    for i in np.unique(which):
        sel = which == i
        door = doors[i]
        out[sel] = np.stack(ground_truth_features(poses[sel, 0], poses[sel, 1], poses[sel, 2], door.centre,
                                                  door.normal), axis=1)
    return out


def _scans(world: World, robots: list[_Robot], laser: LaserSpec) -> np.ndarray:
    """This tick's scan of each robot: cast now, or a laser with its own rate's latest scan."""
    if laser.rate_hz is not None:
        return np.stack([r.stream.ranges[-1] for r in robots])
    poses = np.array([r.pose for r in robots]).reshape(-1, 3)
    return scan_batch(world.segments, poses, laser, [r.rng for r in robots])


def _move(world: World, robots: list[_Robot], cmds, k: int, laser, robot, settings) -> list[bool]:
    """One tick of motion for each robot; returns which robots ended (outcome set)."""
    subs, vels = [], []
    for r, cmd in zip(robots, cmds, strict=True):
        sub, vel = step(r.pose, r.vel, cmd, settings.dt, robot, settings.substeps)
        subs.append(sub)
        vels.append(vel)
    pts = np.concatenate([s[1:] for s in subs])
    gaps = clearance(world.segments, pts[:, 0], pts[:, 1]).reshape(len(robots), -1).min(axis=1)
    ended = []
    for r, cmd, sub, vel, gap in zip(robots, cmds, subs, vels, gaps, strict=True):
        vel_start, r.vel = r.vel, vel
        if settings.stop_distance is not None and gap < robot.radius + settings.stop_distance:
            r.outcome = "stopped"
            ended.append(True)
            continue
        r.path.extend(sub[1:])
        if gap < robot.radius:
            r.outcome = "collision"
            ended.append(True)
            continue
        r.pose = tuple(float(x) for x in sub[-1])
        if r.stream is not None:
            r.stream.publish_tick(world.segments, sub, vel_start, cmd, k, settings.dt, laser, robot, r.rng)
        r.next_door, missed = cross_doors(world.doors, r.next_door, sub, r.signed, r.deviations)
        if missed:
            r.outcome = "missed"
        elif passed_doors(world.doors, r.next_door, r.pose, settings):
            r.outcome = "success"
        ended.append(missed or r.outcome == "success")
    return ended


def run_episodes(
    world: World,
    starts: np.ndarray,
    controller: ModelController,
    rngs: list[np.random.Generator],
    laser: LaserSpec,
    robot: RobotSpec,
    settings: EpisodeSettings,
    excitations: list[np.ndarray | None] | None = None,
) -> list[EpisodeLog]:
    """Simulate ``len(starts)`` episodes together; log ``i`` is ``run_episode(world, starts[i], ...)``'s.

    Parameters
    ----------
    starts : np.ndarray, shape (n, 3)
        Start poses (x, y, theta).
    controller : ModelController
        The controller every robot runs (its models and rules; its own state is not used).
    rngs : list of np.random.Generator, length n
        Each episode's range (and command) noise stream.
    excitations : list of (settings.max_ticks, 2) arrays or None, optional
        Each episode's designed excitation.
    """
    n = len(starts)
    excitations = excitations or [None] * n
    robots = []
    for i in range(n):
        pose = tuple(float(v) for v in starts[i])
        stream = None if laser.rate_hz is None else ScanStream(laser.rate_hz)
        r = _Robot(np.asarray(starts[i], dtype=np.float64), rngs[i], excitations[i], stream, pose)
        r.path.append(np.array(pose))
        if stream is not None:
            stream.publish(world.segments, pose, laser, r.rng, 0)
        robots.append(r)
    batch = BatchController(controller, n)
    active = np.arange(n)
    for k in range(settings.max_ticks):
        run = [robots[i] for i in active]
        ranges = _scans(world, run, laser)
        c = batch.command(ranges, k, active)
        rows = [_Row(c, j) for j in range(active.size)]
        cmds = [_applied(row, r, k, robot, settings) for row, r in zip(rows, run, strict=True)]
        batch.commit(active, np.array([v for v, _ in cmds]), np.array([w for _, w in cmds]))
        truth = _truth(world, run)
        for j, r in enumerate(run):
            r.ticks.record(k * settings.dt, r.pose, cmds[j], rows[j], truth[j], ranges[j])
        if k == settings.max_ticks - 1:
            break
        ended = _move(world, run, cmds, k, laser, robot, settings)
        active = active[~np.array(ended, dtype=bool)]
        if not active.size:
            break
    return [
        r.ticks.log(r.start, r.outcome, settings, r.deviations, r.signed, r.path, r.stream, r.excitation)
        for r in robots
    ]

