"""Sets of episodes: seeded starts, one picklable job per episode, tables of results.

:func:`plan_jobs` turns the experiment description into one :class:`EpisodeJob`
per episode; :func:`simulate_episode` (module level, so a process pool can
run it) runs one job and writes its MCAP log; :func:`collect` turns the
results into the ``episodes``, ``ticks`` and ``summary`` tables.

Seeding: ``SeedSequence(seed)`` spawns one child for the start poses and one
per episode for its range noise, so the starts depend only on the seed,
region and episode count (two controllers run with one seed start from the
same poses: paired comparisons), and an episode's result does not depend on
which worker ran it. A designed excitation has seeds of its own:
``SeedSequence(excitation_seed)`` spawns one child per episode, so the signal
is independent of the state, of the range noise and of the controller (two
controllers run with one excitation seed get the same signals), and runs
without an excitation draw exactly what they drew before.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.excitation import ExcitationSpec, signal
from plugins.laser.coarse import CoarseCoding
from plugins.narmax.model import models_from_table
from plugins.scitos.controllers import COMMANDS, FEATURES, ModelController
from plugins.scitos.episode import EpisodeLog, EpisodeSettings, run_episode
from plugins.scitos.episode_batch import run_episodes
from plugins.scitos.laser import LaserSpec
from plugins.scitos.mcap_log import write_episode_mcap
from plugins.scitos.robot import RobotSpec
from plugins.scitos.traversal_metrics import median_ci
from plugins.scitos.world import World, load_world, scenario_path

#: Episodes per work item of the batched simulator: every stage of the paper's configs is one batch
#: (at most 46 episodes); larger stages are split so a process pool can share them out.
BATCH_SIZE = 64
#: Memory a batch may hold in scans (its logs' ranges and the ray caster's per-tick arrays).
BATCH_BYTES = 256 * 2**20


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller drives, as plain data (model tables pickle, compiled models do not)."""

    kind: str = "hardwired"  # hardwired | model | blind
    models: tuple[Any, ...] = ()  # pipeline.Table model tables
    v_equilibrium: float | None = None
    coding: CoarseCoding = CoarseCoding()  # how the simulator codes u1..uN for the models
    blind_door_passed: bool = False  # blind: a predicted d <= 0 counts as the door lost
    blind_door_latched: bool = False  # with blind_door_passed: once passed, passed for the episode

    def build(self, laser: LaserSpec) -> ModelController:
        """The controller object for one process."""
        controller_models: dict[str, Any] = {}
        perception: dict[str, Any] = {}
        if self.kind != "hardwired":
            for table in self.models:
                for out, m in ((o, m.process()) for o, m in models_from_table(table).items()):  # no noise part
                    if out in COMMANDS:
                        controller_models[out] = m
                    elif out in FEATURES:
                        perception[out] = m
                    else:
                        raise InputError(
                            f"a model for {out!r} cannot drive the simulator: outputs must be "
                            "v, omega (controllers) or d, alpha, beta (perception)"
                        )
        return ModelController(
            laser,
            models=controller_models,
            perception=perception if self.kind == "blind" else {},
            blind=self.kind == "blind",
            v_equilibrium=self.v_equilibrium,
            coding=self.coding,
            blind_door_passed=self.blind_door_passed,
            blind_door_latched=self.blind_door_latched,
        )


@dataclass(frozen=True)
class EpisodeJob:
    """Everything one episode needs, picklable."""

    episode: int
    scenario: str
    door_width: float | tuple[float, ...] | None
    start: tuple[float, float, float]
    noise_seed: np.random.SeedSequence
    controller: ControllerSpec
    laser: LaserSpec
    robot: RobotSpec
    settings: EpisodeSettings
    mcap_path: str | None = None
    excitation: ExcitationSpec | None = None
    excitation_seed: np.random.SeedSequence | None = None


@dataclass
class Excitation:
    """A designed excitation for a set of episodes: the signal and its own seed."""

    spec: ExcitationSpec
    seed: int


@dataclass
class EpisodeResult:
    """What a job returns to the stage process."""

    episode: int
    log: EpisodeLog
    mcap_path: str | None = None
    extras: dict[str, Any] = field(default_factory=dict)


def plan_jobs(
    world: World,
    scenario: str,
    door_width: float | tuple[float, ...] | None,
    region: str,
    episodes: int,
    seed: int,
    controller: ControllerSpec,
    laser: LaserSpec,
    robot: RobotSpec,
    settings: EpisodeSettings,
    files_dir: Path | None,
    excitation: Excitation | None = None,
) -> list[EpisodeJob]:
    """One job per episode with its seeded start (``files_dir`` None: no MCAP logs)."""
    if region not in world.regions:
        raise InputError(
            f"scenario {world.name!r} has no region {region!r}; it has {sorted(world.regions)}"
        )
    ss = np.random.SeedSequence(seed)
    start_seq, *noise_seqs = ss.spawn(episodes + 1)
    starts = world.regions[region].sample(np.random.default_rng(start_seq), episodes)
    excitation_seqs = (
        [None] * episodes if excitation is None else np.random.SeedSequence(excitation.seed).spawn(episodes)
    )
    return [
        EpisodeJob(
            episode=i,
            scenario=scenario,
            door_width=door_width,
            start=tuple(float(v) for v in starts[i]),
            noise_seed=noise_seqs[i],
            controller=controller,
            laser=laser,
            robot=robot,
            settings=settings,
            mcap_path=None if files_dir is None else str(Path(files_dir) / f"episode_{i:03d}.mcap"),
            excitation=None if excitation is None else excitation.spec,
            excitation_seed=excitation_seqs[i],
        )
        for i in range(episodes)
    ]


def _mtime_ns(scenario: str) -> int:
    """Modification time of the scenario file, so an edited file is loaded afresh."""
    return scenario_path(scenario).stat().st_mtime_ns


@functools.lru_cache(maxsize=8)
def _cached_world(
    scenario: str, door_width: float | tuple[float, ...] | None, mtime_ns: int
) -> World:
    """:func:`load_world` once per process and scenario file version (parsing YAML costs ~3 ms,
    as much as simulating 10 ticks); callers never modify a World."""
    return load_world(scenario, list(door_width) if isinstance(door_width, tuple) else door_width)


def simulate_episode(job: EpisodeJob) -> EpisodeResult:
    """Run one episode (and write its MCAP log when the job names a path)."""
    world = _cached_world(job.scenario, job.door_width, _mtime_ns(job.scenario))
    controller = job.controller.build(job.laser)
    excitation = None
    if job.excitation is not None:
        rng = np.random.default_rng(job.excitation_seed)
        excitation = signal(job.excitation, job.settings.max_ticks, job.settings.dt, rng)
    log = run_episode(
        world,
        np.array(job.start),
        controller,
        np.random.default_rng(job.noise_seed),
        job.laser,
        job.robot,
        job.settings,
        excitation,
    )
    return _finish(job, log)


def batch_size(laser: LaserSpec, settings: EpisodeSettings) -> int:
    """Episodes per batch: :data:`BATCH_SIZE`, fewer when a batch's scans would pass :data:`BATCH_BYTES`.

    An episode holds up to ``max_ticks`` scans of float64 ranges until its log is written, and
    every tick's ray casting a few (segments x beams) arrays per robot (counted as 64 scans).
    """
    per_episode = 8 * laser.n_beams * (settings.max_ticks + 64)
    return int(min(BATCH_SIZE, max(1, BATCH_BYTES // per_episode)))


def batches(jobs: Sequence[EpisodeJob], size: int = BATCH_SIZE) -> list[tuple[EpisodeJob, ...]]:
    """The jobs in consecutive batches of at most ``size`` episodes, one work item each."""
    return [tuple(jobs[i : i + size]) for i in range(0, len(jobs), size)]


def simulate_batch(jobs: tuple[EpisodeJob, ...]) -> list[EpisodeResult]:
    """Run a batch of episodes together (:func:`run_episodes`): the results of :func:`simulate_episode` for each.

    The jobs share a scenario, controller, laser, base and settings (one stage's jobs);
    each keeps its own start, noise stream, excitation and MCAP path.
    """
    if not jobs:
        return []
    job = jobs[0]
    world = _cached_world(job.scenario, job.door_width, _mtime_ns(job.scenario))
    excitations = [
        None if j.excitation is None
        else signal(j.excitation, j.settings.max_ticks, j.settings.dt, np.random.default_rng(j.excitation_seed))
        for j in jobs
    ]
    logs = run_episodes(
        world,
        np.array([j.start for j in jobs]).reshape(-1, 3),
        job.controller.build(job.laser),
        [np.random.default_rng(j.noise_seed) for j in jobs],
        job.laser,
        job.robot,
        job.settings,
        excitations,
    )
    return [_finish(j, log) for j, log in zip(jobs, logs, strict=True)]


def _finish(job: EpisodeJob, log: EpisodeLog) -> EpisodeResult:
    """Write the episode's MCAP log when the job names a path; drop the scans from what is returned."""
    if job.mcap_path is not None:
        write_episode_mcap(Path(job.mcap_path), log, job.laser, job.settings.dt, job.episode)
    log.ranges = np.empty((0, 0))  # the scans live in the MCAP file; do not ship them back
    log.scans = None
    return EpisodeResult(job.episode, log, job.mcap_path)


def _domain_columns(lg: EpisodeLog) -> dict[str, float | None]:
    """An episode's outside share and domain score (plugins/scitos/domain_monitor.py); None: not judged."""
    if lg.domain_distance is None:
        return {"outside_share": None, "domain_score": None}
    judged = np.isfinite(lg.domain_distance)
    return {
        "outside_share": float(lg.outside[judged].mean()),
        "domain_score": float(lg.domain_distance[judged][0]),
    }


def episodes_table(results: Sequence[EpisodeResult]) -> pl.DataFrame:
    """One row per episode: start, outcome flags, duration, deviations per door line crossed, domain check."""
    rows = []
    for r in results:
        lg = r.log
        rows.append(
            {
                "episode": r.episode,
                "x0": float(lg.start[0]),
                "y0": float(lg.start[1]),
                "theta0": float(lg.start[2]),
                "outcome": lg.outcome,
                "success": lg.outcome == "success",
                "collision": lg.outcome == "collision",
                "timeout": lg.outcome == "timeout",
                "stopped": lg.outcome == "stopped",
                "duration_s": lg.duration,
                "deviation_cm": [100.0 * d for d in lg.deviations],
                "signed_deviation_cm": [100.0 * d for d in lg.signed],
                "n_scans": int(lg.t.size),
                "detected_share": float(lg.detected.mean()) if lg.t.size else 0.0,
                **_domain_columns(lg),
            }
        )
    schema = {
        "episode": pl.Int64,
        "x0": pl.Float64,
        "y0": pl.Float64,
        "theta0": pl.Float64,
        "outcome": pl.String,
        "success": pl.Boolean,
        "collision": pl.Boolean,
        "timeout": pl.Boolean,
        "stopped": pl.Boolean,
        "duration_s": pl.Float64,
        "deviation_cm": pl.List(pl.Float64),
        "signed_deviation_cm": pl.List(pl.Float64),
        "n_scans": pl.Int64,
        "detected_share": pl.Float64,
        "outside_share": pl.Float64,
        "domain_score": pl.Float64,
    }
    return pl.DataFrame(rows, schema=schema)


def ticks_table(results: Sequence[EpisodeResult]) -> pl.DataFrame:
    """One row per scan: pose, applied command, ground truth and the features the controller used."""
    parts = []
    for r in results:
        lg = r.log
        n = lg.t.size
        parts.append(
            pl.DataFrame(
                {
                    "episode": np.full(n, r.episode, dtype=np.int64),
                    "k": np.arange(n, dtype=np.int64),
                    "t": lg.t,
                    "x": lg.pose[:, 0],
                    "y": lg.pose[:, 1],
                    "theta": lg.pose[:, 2],
                    "v": lg.cmd[:, 0],
                    "omega": lg.cmd[:, 1],
                    "gt_d": lg.truth[:, 0],
                    "gt_alpha": lg.truth[:, 1],
                    "gt_beta": lg.truth[:, 2],
                    "d": lg.features[:, 0],
                    "alpha": lg.features[:, 1],
                    "beta": lg.features[:, 2],
                    "detected": lg.detected,
                    **_tick_extras(lg, n),
                }
            )
        )
    return pl.concat(parts, how="diagonal_relaxed").fill_nan(None) if parts else pl.DataFrame()


def _tick_extras(lg: EpisodeLog, n: int) -> dict[str, np.ndarray]:
    """The domain check per tick, and with an excitation the demonstrator's command and the signal."""
    nan = np.full(n, np.nan)
    out = {
        "outside_domain": nan if lg.outside is None else lg.outside,  # 1/0, null: not judged
        "domain_distance": nan if lg.domain_distance is None else lg.domain_distance,
    }
    if lg.excitation is not None:
        out |= {
            "demonstrator_v": lg.demo_cmd[:, 0], "demonstrator_omega": lg.demo_cmd[:, 1],
            "excitation_v": lg.excitation[:, 0], "excitation_omega": lg.excitation[:, 1],
        }
    return out


def summary_table(
    episodes: pl.DataFrame, n_doors: int, confidence: float = 0.95, domain_warn: float = 0.1
) -> pl.DataFrame:
    """Per door line: success rate, outcome counts, median deviation (cm) with its CI, the domain check.

    ``outside_share`` is the mean of the judged episodes' shares of steps outside the models'
    domain, ``episodes_outside`` the number of episodes above ``domain_warn`` (null: not judged).
    """
    rows = []
    n = episodes.height
    shares = episodes["outside_share"].drop_nulls()
    for door in range(n_doors):
        devs = np.array(
            [d[door] for d in episodes["deviation_cm"].to_list() if len(d) > door], dtype=np.float64
        )
        med, lo, hi = median_ci(devs, confidence)
        rows.append(
            {
                "door": door,
                "episodes": n,
                "successes": int(episodes["success"].sum()),
                "success_rate": float(episodes["success"].mean()) if n else float("nan"),
                "collisions": int(episodes["collision"].sum()),
                "timeouts": int(episodes["timeout"].sum()),
                "missed": int((episodes["outcome"] == "missed").sum()),
                "stopped": int(episodes["stopped"].sum()),
                "crossings": int(devs.size),
                "median_deviation_cm": med,
                "ci_low_cm": lo,
                "ci_high_cm": hi,
                "confidence": confidence,
                "outside_share": float(shares.mean()) if shares.len() else None,
                "episodes_outside": int((shares > domain_warn).sum()) if shares.len() else None,
            }
        )
    return pl.DataFrame(rows, schema_overrides={"outside_share": pl.Float64, "episodes_outside": pl.Int64})
