"""Stages ``scitos.simulate`` (closed-loop door traversal runs, MCAP logs), ``scitos.compare`` and
``scitos.domain_check`` (does the domain check of the first scan predict which starts fail?)."""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
import polars as pl
from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from pipeline import DataError, Params, StageContext, Table, data_errors
from plugins.errors import InputError
from plugins.excitation import KINDS, ExcitationSpec
from plugins.laser.coding_params import SectorCodingParams
from plugins.narmax.validation.domain import roc_auc
from plugins.scitos.episode import EpisodeSettings
from plugins.scitos.episode_set import (
    ControllerSpec,
    Excitation,
    batch_size,
    batches,
    episodes_table,
    plan_jobs,
    simulate_batch,
    summary_table,
    ticks_table,
)
from plugins.scitos.laser import LaserSpec
from plugins.scitos.plots import plot_trajectories
from plugins.scitos.robot import RobotSpec
from plugins.scitos.traversal_metrics import mann_whitney, median_ci
from plugins.scitos.world import ScenarioError, load_world, scenario_path

HOKUYO_FOV_DEG = 681 * 360 / 1024  # the URG-04LX: 682 beams 360/1024 degrees apart


class LaserParams(Params):
    """The simulated scanner (defaults: the paper's Hokuyo URG-04LX)."""

    beams: int = Field(682, ge=2, le=100_000, description="Number of beams.")
    fov_deg: float = Field(
        HOKUYO_FOV_DEG,
        gt=0,
        le=360,
        description="Field of view (degrees), centred ahead: first to last beam below 360 "
        "(increment fov / (beams - 1)); 360 is a full circle without a repeated beam "
        "(increment 360 / beams). Default: the Hokuyo's 681 x 360/1024.",
    )
    range_min: float = Field(0.02, ge=0, description="Minimum range (m).")
    range_max: float = Field(4.0, gt=0, description="Maximum range (m); farther reads +inf.")
    noise: float = Field(0.01, ge=0, description="Gaussian range noise sigma (m).")
    rate_hz: float | None = Field(
        None,
        gt=0,
        le=1000,
        description="Scans per second, from t = 0; the controller keeps its period dt and reads "
        "the latest scan at or before each tick, and the log holds every scan. None: one scan "
        "per control tick (the paper's 4 Hz logs).",
    )

    resolution: float | None = Field(
        None,
        gt=0,
        description="Range resolution of the driver (m, e.g. 0.001 for whole millimetres); "
        "None: ranges not rounded.",
    )

    @model_validator(mode="after")
    def _ranges_ordered(self) -> LaserParams:
        if self.range_min >= self.range_max:
            raise ValueError(
                f"range_min must be < range_max. Got {self.range_min} >= {self.range_max}"
            )
        return self

    def spec(self) -> LaserSpec:
        return LaserSpec.from_fov(
            self.beams,
            self.fov_deg,
            range_min=self.range_min,
            range_max=self.range_max,
            noise=self.noise,
            rate_hz=self.rate_hz,
            resolution=self.resolution,
        )


class RobotParams(Params):
    """The simulated base (defaults: the Scitos G5); a disc with unicycle kinematics."""

    radius: float = Field(0.30, gt=0, description="Radius of the base (m), for collisions.")
    v_max: float = Field(0.6, gt=0, description="Linear velocity limit (m/s).")
    v_min: float = Field(
        0.0, le=0, description="Lowest linear velocity (m/s); 0: the robot never reverses."
    )
    omega_max: float = Field(1.5, gt=0, description="Angular velocity limit (rad/s).")
    accel_max: float = Field(1.0, gt=0, description="Linear acceleration limit (m/s^2).")
    alpha_max: float = Field(3.0, gt=0, description="Angular acceleration limit (rad/s^2).")

    def spec(self) -> RobotSpec:
        return RobotSpec(**self.model_dump())


class ExcitationParams(Params):
    """A designed excitation added to the controller's commands (plugins/excitation.py)."""

    kind: Literal[KINDS] = Field(  # type: ignore[valid-type]
        "gaussian", description="prbs (random binary), multisine (flat in the band) or gaussian (band-limited noise)."
    )
    amplitude: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] = Field(
        ..., description="Per command (v m/s, omega rad/s): the peak (prbs, multisine) or the standard "
        "deviation (gaussian); 0 leaves that command unexcited.",
    )
    band: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(gt=0)]] = Field(
        (0.0, 1.0), description="Frequency band [low, high] in Hz, at most the Nyquist rate 1 / (2 dt)."
    )
    seed: int = Field(0, ge=0, description="Seed of the signals (one per episode), independent of `seed`.")
    stop_distance: float = Field(
        0.05, ge=0, description="Safety: a run whose next step would bring the base within this distance "
        "of a wall (m) is stopped (outcome `stopped`, counted in the summary).",
    )

    def spec(self) -> ExcitationSpec:
        return ExcitationSpec(self.kind, tuple(self.amplitude), tuple(self.band))


class SimulateParams(Params):
    scenario: str = Field(
        "door", description="Built-in scenario (door, two_doors) or path of a YAML world."
    )
    door_width: float | list[float] | None = Field(
        None, description="Override the opening width (m) of every door, or of each door in order."
    )
    region: str = Field("A", description="Start region: A (training) or B (further, more oblique).")
    episodes: int = Field(23, ge=1, le=10_000, description="Number of episodes (runs).")
    seed: int = Field(0, ge=0, description="Seed of the start poses and the range noise.")
    controller: Literal["hardwired", "model", "blind"] = Field(
        "hardwired",
        description="hardwired: v = d/40 + 1/10, omega = beta/2 - alpha/4 from the scan; model: the "
        "`models` input drives (a missing v or omega model falls back to the hard-wired law); "
        "blind: perception models (d, alpha, beta) replace the scan after the first one.",
    )
    v_equilibrium: float | None = Field(
        None,
        gt=0,
        description="Raise v to this value (m/s) when the model's v falls below it, "
        "so a controller with v = 0 at the door centre passes the door (the paper uses 0.1).",
    )
    blind_door_passed: bool = Field(
        False,
        description="With controller blind: a predicted d <= 0 (at or past the door centre, where d, alpha and "
        "beta are singular) counts as the door lost, and the robot drives on straight as a sighted one does "
        "when its laser loses the door. Off: the paper's blind runs, which steer on the prediction to the end.",
    )
    blind_door_latched: bool = Field(
        False,
        description="With blind_door_passed: once a predicted d <= 0 the door stays passed for the rest of the "
        "episode (a blind robot past the door centre cannot come back to it driving on), so predictions past the "
        "singularity that return to d > 0 are not steered on. Off: each tick judged on its own prediction.",
    )
    coarse_code: SectorCodingParams = Field(
        default_factory=SectorCodingParams,
        description="How a model's u1..uN are coded from the simulated scan: set it as in the "
        "laser.coarse_code stage the model was trained on (default the paper's 11 sector means).",
    )
    laser: LaserParams = Field(
        default_factory=LaserParams,
        description="The scanner: beams, fov_deg, range_min, range_max, noise, rate_hz, resolution.",
    )
    robot: RobotParams = Field(
        default_factory=RobotParams,
        description="The base: radius, v_max, v_min, omega_max, accel_max, alpha_max.",
    )
    command_noise: tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]] = Field(
        (0.0, 0.0),
        description="Gaussian sigma added to the commanded (v m/s, omega rad/s) before the limits: a "
        "demonstrator's variability. Closed-loop commands are exact functions of the scan, so models "
        "of how actions change perception (Table 5) need this excitation to be identifiable.",
    )
    excitation: ExcitationParams | None = Field(
        None,
        description="A designed excitation {kind, amplitude: [v, omega], band: [lo, hi] Hz, seed, stop_distance} "
        "added to the controller's command before the limits, independent of the state; /cmd_vel logs the "
        "applied command, /demonstrator/cmd_vel the controller's own and /excitation the signal.",
    )
    domain_warn: float = Field(
        0.1, ge=0, le=1, description="Warn about episodes with more than this share of their steps outside "
        "the driving models' training domain (the episodes' outside_share).",
    )
    dt: float = Field(0.25, gt=0, description="Control and logging period (s).")
    max_time: float = Field(60.0, gt=0, description="Timeout of an episode (s).")
    pass_distance: float = Field(
        0.5, gt=0, description="Distance past the last door line that ends an episode (m)."
    )
    log: bool = Field(True, description="Write one MCAP file per episode.")
    plot: bool = Field(True, description="Draw the trajectory plot.")

    @field_validator("scenario")
    @classmethod
    def _scenario_exists(cls, value: str) -> str:
        try:
            scenario_path(value)
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        return value

    @field_validator("door_width")
    @classmethod
    def _positive_widths(cls, value):
        widths = [value] if isinstance(value, float | int) else (value or [])
        if any(w <= 0 for w in widths):
            raise ValueError(f"door widths must be > 0. Got {value}")
        return value

    @model_validator(mode="after")
    def _scenario_loads(self):
        try:
            world = load_world(self.scenario, self.door_width)
        except ScenarioError as exc:
            raise ValueError(str(exc)) from None
        if self.region not in world.regions:
            raise ValueError(
                f"scenario {self.scenario!r} has no start region {self.region!r}; it has {sorted(world.regions)}"
            )
        return self

    @model_validator(mode="after")
    def _latch_needs_the_rule(self):
        if self.blind_door_latched and not self.blind_door_passed:
            raise ValueError("blind_door_latched latches the blind_door_passed rule: set blind_door_passed: true too")
        return self

    @model_validator(mode="after")
    def _excitation_drivable(self):
        """The band within the Nyquist rate of ``dt``, the amplitude within the robot's limits (errors name the field)."""
        if self.excitation is None:
            return self
        spec = self.excitation.spec()
        for field, limits in (("band", None), ("amplitude", (self.robot.v_max, self.robot.omega_max))):
            try:
                spec.check(self.dt, limits)
            except InputError as exc:
                error = PydanticCustomError("excitation", "{detail}", {"detail": exc.detail})
                value = getattr(self.excitation, field)
                raise ValidationError.from_exception_data(
                    "SimulateParams", [InitErrorDetails(type=error, loc=("excitation", field), input=value)]
                ) from None
        return self


def _models(inputs: dict, params: SimulateParams, ctx: StageContext) -> list[Table]:
    """The model tables on the ``models`` input, checked against the controller kind."""
    models = [t for t in (inputs.get("models") or []) if t is not None]
    if params.controller in ("model", "blind") and not models:
        raise DataError(
            f"controller {params.controller!r} needs model tables on the `models` input",
            source="models",
        )
    if params.controller == "hardwired" and models:
        ctx.warn("controller is 'hardwired': the model tables on the `models` input are not used")
    return models


def _controller(params: SimulateParams, models: list[Table], laser: LaserSpec) -> ControllerSpec:
    """The controller as plain data, built once here so a model problem fails once, named."""
    spec = ControllerSpec(
        params.controller, tuple(models), params.v_equilibrium, params.coarse_code.coding(),
        blind_door_passed=params.blind_door_passed, blind_door_latched=params.blind_door_latched,
    )
    try:
        spec.build(laser)
    except (ValueError, KeyError) as exc:  # InputError from the controller, model-table errors
        raise DataError(getattr(exc, "detail", None) or str(exc), source="models") from None
    return spec


def _report_domain(ctx: StageContext, episodes: pl.DataFrame, limit: float) -> None:
    """The outside share as a metric, and a warning naming the episodes that left the models' domain."""
    judged = episodes.filter(pl.col("outside_share").is_not_null())
    if not judged.height:
        return
    ctx.metric("outside_share", float(judged["outside_share"].mean()))
    bad = judged.filter(pl.col("outside_share") > limit).sort("outside_share", descending=True)
    if bad.height:
        names = ", ".join(f"#{e} ({100 * s:.0f}%)" for e, s in bad.select("episode", "outside_share").head(8).iter_rows())
        ctx.warn(
            f"{bad.height} of {judged.height} closed-loop episodes have more than {100 * limit:g}% of their steps "
            f"outside the driving models' training domain: {names}{' ...' if bad.height > 8 else ''}; the models "
            "extrapolate there (train on data that cover these starts, e.g. with an excitation)"
        )


def _report_runs(ctx: StageContext, episodes: pl.DataFrame, summary: pl.DataFrame, ticks, params) -> None:
    """The run's metrics, and a warning naming the episodes that failed."""
    n_ok = int(episodes["success"].sum())
    ctx.metric("success_rate", n_ok / episodes.height)
    ctx.metric("median_deviation_cm", summary["median_deviation_cm"].to_list())
    ctx.metric("scans", ticks.height)
    _report_domain(ctx, episodes, params.domain_warn)
    if int(episodes["stopped"].sum()):
        ctx.warn(f"{int(episodes['stopped'].sum())} of {episodes.height} episodes were stopped short of a wall "
                 f"(excitation.stop_distance)")
    if n_ok < episodes.height:
        failed = episodes.filter(~pl.col("success"))
        ctx.warn(
            f"{failed.height} of {episodes.height} episodes failed: "
            + ", ".join(
                f"#{e} {o}" for e, o in zip(failed["episode"], failed["outcome"], strict=True)
            )
        )


def _plot_table(params: SimulateParams, world, results, ctx: StageContext) -> Table:
    """The trajectory plot (when asked for) as a one-row table naming its file."""
    plot_path = None
    if params.plot:
        plot_path = str(ctx.files_dir / "trajectories.png")
        title = f"{world.name}, region {params.region}, {params.controller}"
        plot_trajectories(
            world, [r.log.path for r in results], [r.log.outcome for r in results], plot_path, title
        )
    return Table(
        pl.DataFrame({"path": [plot_path]}, schema={"path": pl.String}),
        {"kind": "scitos.plot"},
        files=("path",) if plot_path else (),
    )


@data_errors(InputError)
def scitos_simulate(inputs: dict, params: SimulateParams, ctx: StageContext) -> dict:
    """Run door traversal episodes in closed loop; log MCAP files, episodes, ticks, summary, plot."""
    models = _models(inputs, params, ctx)
    world = load_world(params.scenario, params.door_width)
    laser, robot = params.laser.spec(), params.robot.spec()
    settings = EpisodeSettings(
        dt=params.dt, max_time=params.max_time, pass_distance=params.pass_distance,
        command_noise=tuple(params.command_noise),
        stop_distance=None if params.excitation is None else params.excitation.stop_distance,
    )
    spec = _controller(params, models, laser)
    width = tuple(params.door_width) if isinstance(params.door_width, list) else params.door_width
    jobs = plan_jobs(
        world, params.scenario, width, params.region, params.episodes, params.seed, spec,
        laser, robot, settings, ctx.files_dir if params.log else None,
        None if params.excitation is None else Excitation(params.excitation.spec(), params.excitation.seed),
    )
    if params.log or params.plot:
        ctx.files_dir.mkdir(parents=True, exist_ok=True)
    # the batched simulator: each item advances its episodes together (per episode: simulate_episode)
    items = batches(jobs, batch_size(laser, settings))
    results = [r for batch in ctx.map(simulate_batch, items, desc="episode batches") for r in batch]
    episodes = episodes_table(results)
    summary = summary_table(episodes, len(world.doors), domain_warn=params.domain_warn)
    ticks = ticks_table(results)
    _report_runs(ctx, episodes, summary, ticks, params)
    meta = {
        "kind": "scitos.episodes",
        "scenario": world.name,
        "region": params.region,
        "controller": params.controller,
        "excitation": None if params.excitation is None else params.excitation.model_dump(),
        "doors": [
            {"centre": list(d.centre), "normal": list(d.normal), "width": d.width}
            for d in world.doors
        ],
    }
    logs = pl.DataFrame(
        {"episode": [r.episode for r in results], "path": [r.mcap_path for r in results]},
        schema={"episode": pl.Int64, "path": pl.String},
    )
    return {
        "logs": Table(logs, {**meta, "kind": "scitos.logs"}, files=("path",) if params.log else ()),
        "episodes": Table(episodes, meta),
        "ticks": Table(ticks, {**meta, "kind": "scitos.ticks"}),
        "summary": Table(summary, {**meta, "kind": "scitos.summary"}),
        "plot": _plot_table(params, world, results, ctx),
    }


class CompareParams(Params):
    door: int = Field(
        0, ge=0, description="Which door line's deviations to compare (0 = the first)."
    )
    confidence: float = Field(
        0.95, gt=0, lt=1, description="Coverage of the confidence intervals of the medians."
    )


def _deviations(table: Table, door: int, name: str) -> np.ndarray:
    if "deviation_cm" not in table.df.columns:
        raise DataError(
            "not an episodes table of scitos.simulate: no deviation_cm column", source=name
        )
    return np.array(
        [d[door] for d in table.df["deviation_cm"].to_list() if len(d) > door], dtype=np.float64
    )


@data_errors(InputError)
def scitos_compare(inputs: dict, params: CompareParams, ctx: StageContext) -> pl.DataFrame:
    """Mann-Whitney U test between two sets of runs' deviations, with both medians and their CIs."""
    a = _deviations(inputs["a"], params.door, "a")
    b = _deviations(inputs["b"], params.door, "b")
    u, p = mann_whitney(a, b)
    ma, la, ha = median_ci(a, params.confidence)
    mb, lb, hb = median_ci(b, params.confidence)
    ctx.metric("p_value", p)
    return pl.DataFrame(
        {
            "door": [params.door],
            "n_a": [a.size],
            "median_a_cm": [ma],
            "ci_low_a_cm": [la],
            "ci_high_a_cm": [ha],
            "n_b": [b.size],
            "median_b_cm": [mb],
            "ci_low_b_cm": [lb],
            "ci_high_b_cm": [hb],
            "u_statistic": [u],
            "p_value": [p],
        }
    )


class DomainCheckParams(Params):
    score: str = Field(
        "domain_score", description="Episodes column that scores a start before it is driven "
        "(default: the first step's nearest-neighbour distance over the domain's 0.99 threshold).",
    )
    threshold: float = Field(
        1.0, description="Score above which a start is flagged (1: the edge of the training domain).",
    )


def _scored(table: Table, name: str, score: str) -> pl.DataFrame:
    """An episodes table's scores and failures; an error names the input when a column is missing."""
    missing = [c for c in (score, "success") if c not in table.df.columns]
    if missing:
        raise DataError(f"not an episodes table of scitos.simulate: no column {', '.join(missing)}", source=name)
    df = table.df.select(pl.col(score).cast(pl.Float64).alias("score"), (~pl.col("success")).alias("failed"))
    return df.with_columns(pl.lit(name).alias("source"))


def _auc_row(source: str, df: pl.DataFrame, threshold: float) -> dict:
    scored = df.filter(pl.col("score").is_not_null() & pl.col("score").is_not_nan())
    failed = scored["failed"].to_numpy()
    flagged = scored["score"].to_numpy() > threshold
    return {
        "source": source, "episodes": df.height, "scored": scored.height,
        "failures": int(failed.sum()), "successes": int((~failed).sum()),
        "auc": roc_auc(scored["score"].to_numpy(), failed),
        "flagged_failures": int((flagged & failed).sum()), "flagged_successes": int((flagged & ~failed).sum()),
    }  # fmt: skip


@data_errors(InputError)
def scitos_domain_check(inputs: dict, params: DomainCheckParams, ctx: StageContext) -> pl.DataFrame:
    """ROC AUC of a per-start domain score for predicting failure, per episodes table and over all of them."""
    tables = [t for t in inputs["episodes"] if t is not None]
    parts = [_scored(t, t.source or f"episodes[{i}]", params.score) for i, t in enumerate(tables)]  # a variant's source names it
    rows = [_auc_row(p["source"][0], p, params.threshold) for p in parts if p.height]
    allrows = pl.concat(parts) if parts else pl.DataFrame()
    rows.append(_auc_row("all", allrows, params.threshold) if parts else {})
    out = pl.DataFrame(rows)
    total = rows[-1]
    ctx.metric("auc", total.get("auc"))
    if total and total["scored"] < total["episodes"]:
        ctx.warn(f"{total['episodes'] - total['scored']} of {total['episodes']} episodes have no {params.score} "
                 "(their models record no training domain, or no step was judged): left out of the AUC")
    return out
