"""One door traversal episode: scan, command, move, until through the last door, a crash or timeout.

Every ``dt`` (250 ms, the paper's logging period) the laser is read, the
controller computes a command from that scan, the command is clipped to the
velocity limits and the base follows it (at the acceleration limits, exact
arcs) until the next scan. Collisions are checked at every sub-step. The
episode ends with success once the robot centre is ``pass_distance`` past the
last door line, with a collision when the base touches a wall, with a timeout
after ``max_time``, or as a miss when the robot crosses a door line outside
the opening.

A laser with its own rate (``LaserSpec.rate_hz``) publishes scans at
``j / rate_hz`` from the start, each cast from the pose at its stamp (within
a tick, :func:`plugins.scitos.robot.pose_within_tick`), while the controller
keeps its period ``dt`` and reads the latest scan published at or before its
tick (a stamp on the tick counts): a 40 Hz laser under a 4 Hz controller
gives ten scans per command, a 2 Hz laser one fresh scan every other tick.
All published scans go to the log (:class:`ScanStream`); the ticks stay one
row per control tick. Without ``rate_hz`` the scan is taken at each tick,
bit for bit as before.

A designed excitation (:mod:`plugins.excitation`) is an ``(n, 2)``
signal drawn before the run and added to the controller's command (after the
command noise, before the limits); the log keeps the controller's own
command (the demonstrator's label) and the signal beside the applied one.
Excited runs are kept safe: a run whose next step would bring the base
within ``stop_distance`` of a wall stops where it is (outcome ``stopped``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plugins.laser.door import ground_truth_features
from plugins.scitos.controllers import ModelController
from plugins.scitos.laser import LaserSpec, scan
from plugins.scitos.robot import RobotSpec, clearance, limit_command, pose_within_tick, step
from plugins.scitos.world import World


@dataclass(frozen=True)
class EpisodeSettings:
    """Timing and ending rules of an episode."""

    dt: float = 0.25
    max_time: float = 60.0
    pass_distance: float = 0.5  # m past the last door line
    substeps: int = 5
    # Gaussian sigma added to (v, omega) before the limits: a demonstrator's variability, the
    # excitation that makes the effect of actions identifiable from closed-loop data
    command_noise: tuple[float, float] = (0.0, 0.0)
    # with an excitation: stop a run whose next step would come within this distance of a wall (m)
    stop_distance: float | None = None

    @property
    def max_ticks(self) -> int:
        """Ticks of an episode that runs to its timeout."""
        return int(np.floor(self.max_time / self.dt)) + 1


@dataclass
class ScanStream:
    """The scans of a laser publishing at its own rate: one entry per published scan."""

    rate_hz: float
    t_ns: list[int] = field(default_factory=list)  # stamp from the episode start (ns)
    pose: list[tuple[float, float, float]] = field(default_factory=list)
    ranges: list[np.ndarray] = field(default_factory=list)

    def stamp_ns(self, j: int) -> int:
        return round(j * 1e9 / self.rate_hz)

    def publish(self, segments: np.ndarray, pose, laser: LaserSpec, rng, t_ns: int) -> None:
        self.t_ns.append(t_ns)
        self.pose.append(tuple(float(v) for v in pose))
        self.ranges.append(scan(segments, pose, laser, rng))

    def publish_tick(
        self, segments, poses, vel, cmd, k: int, dt: float, laser, robot, rng
    ) -> None:
        """Publish the scans stamped in tick ``k``'s ``(k dt, (k + 1) dt]``, cast along its path."""
        start_ns, end_ns = round(k * dt * 1e9), round((k + 1) * dt * 1e9)
        j = len(self.t_ns)
        while (ns := self.stamp_ns(j)) <= end_ns:
            tau = min((ns - start_ns) / 1e9, dt)
            self.publish(segments, pose_within_tick(poses, vel, cmd, dt, robot, tau), laser, rng, ns)
            j += 1


@dataclass
class EpisodeLog:
    """Everything one episode produced; arrays have one row per scan (tick)."""

    start: np.ndarray  # (3,) x, y, theta
    t: np.ndarray  # (n,)
    pose: np.ndarray  # (n, 3) pose at the scan
    cmd: np.ndarray  # (n, 2) applied command v, omega (limited), in force until the next scan
    features: np.ndarray  # (n, 3) d, alpha, beta the controller used (NaN when not detected)
    detected: np.ndarray  # (n,) bool
    truth: np.ndarray  # (n, 3) ground-truth d, alpha, beta to the next door
    ranges: np.ndarray  # (n, n_beams) float64 (float32-exact)
    outcome: str  # success | collision | timeout | missed | stopped
    duration: float
    deviations: list[float] = field(
        default_factory=list
    )  # |lateral offset| per door line crossed (m)
    signed: list[float] = field(
        default_factory=list
    )  # lateral offset, + towards the right jamb (m)
    path: np.ndarray | None = None  # (n_sub, 3) pose at every sub-step, for plots
    scans: ScanStream | None = None  # the published scans of a laser with its own rate
    demo_cmd: np.ndarray | None = None  # (n, 2) the controller's own command, with an excitation
    excitation: np.ndarray | None = None  # (n, 2) the excitation added at each tick
    outside: np.ndarray | None = None  # (n,) float: 1 outside the models' domain, 0 inside, NaN not judged
    domain_distance: np.ndarray | None = None  # (n,) NN distance / the domain's 0.99 threshold (NaN: not judged)


def cross_doors(
    doors, next_door: int, sub: np.ndarray, signed: list[float], deviations: list[float]
) -> tuple[int, bool]:
    """Door lines crossed along one tick's sub-step path ``sub``, in order.

    Appends each crossing's lateral offset (interpolated at the crossing) to
    ``signed`` and ``deviations``; returns the next door still ahead and
    whether the robot crossed a door line outside its opening.
    """
    while next_door < len(doors):
        dd = doors[next_door]
        s = dd.signed_distance(sub[:, 0], sub[:, 1])
        cross = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
        if not cross.size:
            break
        i = cross[0]
        f = -s[i] / (s[i + 1] - s[i])
        lat = dd.lateral(
            sub[i, 0] + f * (sub[i + 1, 0] - sub[i, 0]),
            sub[i, 1] + f * (sub[i + 1, 1] - sub[i, 1]),
        )
        signed.append(float(lat))
        deviations.append(abs(float(lat)))
        next_door += 1
        if abs(lat) > dd.width / 2:
            return next_door, True
    return next_door, False


@dataclass
class Ticks:
    """The per-tick rows of an episode as it runs, turned into an :class:`EpisodeLog` at its end."""

    t: list[float] = field(default_factory=list)
    pose: list[tuple[float, float, float]] = field(default_factory=list)
    cmd: list[tuple[float, float]] = field(default_factory=list)
    features: list[tuple[float, float, float]] = field(default_factory=list)
    detected: list[bool] = field(default_factory=list)
    truth: list[tuple[float, ...]] = field(default_factory=list)
    ranges: list[np.ndarray] = field(default_factory=list)
    demo_cmd: list[tuple[float, float]] = field(default_factory=list)
    outside: list[float] = field(default_factory=list)
    distance: list[float] = field(default_factory=list)

    def record(self, t: float, pose, cmd: tuple[float, float], c, truth, ranges: np.ndarray) -> None:
        """One tick: the pose at the scan, the applied command, the features used, the truth."""
        self.demo_cmd.append((c.v, c.omega))
        self.outside.append(np.nan if c.outside is None else float(c.outside))
        self.distance.append(np.nan if c.domain_distance is None else c.domain_distance)
        self.t.append(t)
        self.pose.append(pose)
        self.cmd.append(cmd)
        self.features.append((c.features["d"], c.features["alpha"], c.features["beta"]))
        self.detected.append(c.detected)
        self.truth.append(tuple(float(x) for x in truth))
        self.ranges.append(ranges)

    def log(self, start, outcome: str, settings: EpisodeSettings, deviations: list[float],
            signed: list[float], path: list, stream: ScanStream | None,
            excitation: np.ndarray | None = None) -> EpisodeLog:
        """The finished episode's log (arrays of one row per tick)."""
        n = len(self.t)
        judged = any(np.isfinite(self.distance))
        return EpisodeLog(
            start=np.asarray(start, dtype=np.float64),
            t=np.asarray(self.t),
            pose=np.asarray(self.pose).reshape(n, 3),
            cmd=np.asarray(self.cmd).reshape(n, 2),
            features=np.asarray(self.features, dtype=np.float64).reshape(n, 3),
            detected=np.asarray(self.detected, dtype=bool),
            truth=np.asarray(self.truth).reshape(n, 3),
            ranges=np.stack(self.ranges),
            outcome=outcome,
            duration=float(self.t[-1] + (settings.dt if outcome != "timeout" else 0.0)),
            deviations=deviations,
            signed=signed,
            path=np.asarray(path),
            scans=stream,
            demo_cmd=None if excitation is None else np.asarray(self.demo_cmd).reshape(n, 2),
            excitation=None if excitation is None else np.asarray(excitation[:n], dtype=np.float64),
            outside=np.asarray(self.outside) if judged else None,
            domain_distance=np.asarray(self.distance) if judged else None,
        )


def _command(controller: ModelController, ranges: np.ndarray, k: int, rng: np.random.Generator,
             robot: RobotSpec, settings: EpisodeSettings, excitation: np.ndarray | None):
    """The controller's output for tick ``k`` and the command applied: noise and excitation added, then limited."""
    c = controller.command(ranges, k)
    v, w = c.v, c.omega
    if settings.command_noise != (0.0, 0.0):
        v += rng.normal(0.0, settings.command_noise[0])
        w += rng.normal(0.0, settings.command_noise[1])
    if excitation is not None:
        v += float(excitation[k, 0])
        w += float(excitation[k, 1])
    v, w = limit_command(v, w, robot)
    controller.commit(v, w)
    return c, (v, w)


def passed_doors(doors, next_door: int, pose, settings: EpisodeSettings) -> bool:
    """Whether every door line is crossed and the robot is ``pass_distance`` past the last."""
    return (
        next_door == len(doors)
        and doors[-1].signed_distance(pose[0], pose[1]) >= settings.pass_distance
    )


def run_episode(
    world: World,
    start: np.ndarray,
    controller: ModelController,
    rng: np.random.Generator,
    laser: LaserSpec,
    robot: RobotSpec,
    settings: EpisodeSettings,
    excitation: np.ndarray | None = None,
) -> EpisodeLog:
    """Simulate one episode from ``start`` (x, y, theta) with ``controller``.

    ``rng`` draws the range noise (and the command noise), in the order scan,
    command, scans published during the tick, so the same generator state
    gives the same episode bit for bit. ``excitation`` (``(settings.max_ticks, 2)``, from
    its own generator) is added to the commands; with it, ``settings.stop_distance``
    stops the run short of the walls.
    """
    controller.reset()
    n_max = settings.max_ticks
    doors = world.doors
    pose = tuple(float(v) for v in start)
    vel = (0.0, 0.0)
    next_door = 0
    ticks = Ticks()
    path = [np.array(pose)]
    deviations: list[float] = []
    signed: list[float] = []
    outcome = "timeout"
    stream = None if laser.rate_hz is None else ScanStream(laser.rate_hz)
    if stream is not None:
        stream.publish(world.segments, pose, laser, rng, 0)
    for k in range(n_max):
        # without a rate of its own the laser scans at the tick; else the latest scan counts
        ranges = scan(world.segments, pose, laser, rng) if stream is None else stream.ranges[-1]
        c, cmd = _command(controller, ranges, k, rng, robot, settings, excitation)
        door = doors[min(next_door, len(doors) - 1)]
        truth = ground_truth_features(pose[0], pose[1], pose[2], door.centre, door.normal)
        ticks.record(k * settings.dt, pose, cmd, c, truth, ranges)
        if k == n_max - 1:
            break
        vel_start = vel
        sub, vel = step(pose, vel, cmd, settings.dt, robot, settings.substeps)
        gap = clearance(world.segments, sub[1:, 0], sub[1:, 1]).min()
        if settings.stop_distance is not None and gap < robot.radius + settings.stop_distance:
            outcome = "stopped"  # the safety layer: the base stays where it is
            break
        path.extend(sub[1:])
        if gap < robot.radius:
            outcome = "collision"
            break
        pose = tuple(float(x) for x in sub[-1])
        if stream is not None:
            stream.publish_tick(world.segments, sub, vel_start, cmd, k, settings.dt, laser, robot, rng)
        next_door, missed = cross_doors(doors, next_door, sub, signed, deviations)
        if missed:
            outcome = "missed"
            break
        if passed_doors(doors, next_door, pose, settings):
            outcome = "success"
            break
    return ticks.log(start, outcome, settings, deviations, signed, path, stream, excitation)
