"""Evidence for issue 13: why the blind traversal fails, with which perception models, and what would fix it.

Blind traversal (Figure 17) of the 23 starts of ``blind_runs`` (region A, seed 3) with the
hard-wired law fed by perception models after the first scan, for four model sets:

- ``perception_plus`` as configs/door_perception.yaml identifies it (re-run here from the
  exploration runs with the config's own parameters);
- the paper's linear structure (``perception``), for reference;
- the true kinematic structure (d, v cos(alpha); alpha, omega, v sin(alpha)/d; beta,
  v sin(alpha)/d) with least-squares coefficients from the same data;
- the exact Euler kinematics (dt 0.25 s, no fitting).

Each also with a *past-door rule*: once the predicted d is no longer positive (the robot
believes it is at the door centre, where the polar features are undefined and the laser
loses the door), drive straight, as the sighted controller does without a detection.
Printed: successes of 23 per model set and rule, and the joint free-run (simulation)
error on the training episodes that selection minimises.

    pipe run configs/door_perception.yaml
    pipe show configs/door_perception.yaml explore_features --output /tmp/explore.parquet
    python bench/evidence_blind.py /tmp/explore.parquet
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import polars as pl
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline import SimpleContext, Table  # noqa: E402
from plugins.narmax.estimation.r_factor import r_factor  # noqa: E402
from plugins.narmax.model import Model, models_from_table  # noqa: E402
from plugins.narmax.selection.free_run_scorer import (  # noqa: E402
    FreeRunScorer,
    functions_meta,
    training_segments,
)
from plugins.narmax.stages import OpeParams, RegressorsParams, narmax_ope, narmax_regressors  # noqa: E402
from plugins.scitos.controllers import Command, ModelController  # noqa: E402
from plugins.scitos.episode import EpisodeSettings, run_episode  # noqa: E402
from plugins.scitos.episode_set import ControllerSpec, plan_jobs  # noqa: E402
from plugins.scitos.laser import LaserSpec  # noqa: E402
from plugins.scitos.robot import RobotSpec  # noqa: E402
from plugins.scitos.world import load_world  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "door_perception.yaml"
TRUE = {"d": ["d(k-1)", "v(k-1)*cos_alpha(k-1)"],
        "alpha": ["alpha(k-1)", "omega(k-1)", "v(k-1)*sin_alpha(k-1)*inv_d(k-1)"],
        "beta": ["beta(k-1)", "v(k-1)*sin_alpha(k-1)*inv_d(k-1)"]}  # fmt: skip


class PastDoorStraight(ModelController):
    """Blind controller that drives straight once the predicted d is no longer positive."""

    def command(self, ranges: np.ndarray, k: int) -> Command:
        c = super().command(ranges, k)
        if self.blind and k > 0 and not c.features["d"] > 0:
            hist = self._history.get("v")
            return Command(hist[-1] if hist else 0.0, 0.0, c.features, False)
        return c


def stage_params(stage_id: str) -> dict:
    stages = {s["id"]: s for s in yaml.safe_load(CONFIG.read_text())["stages"]}
    return dict(stages[stage_id].get("with", {}))


def blind_successes(perception: dict[str, Model], rule: bool) -> int:
    world, laser, robot, settings = load_world("door"), LaserSpec(), RobotSpec(), EpisodeSettings()
    jobs = plan_jobs(world, "door", None, "A", 23, 3, ControllerSpec(), laser, robot, settings, None)
    cls = PastDoorStraight if rule else ModelController
    wins = 0
    for job in jobs:
        ctl = cls(laser, perception=perception, blind=True)
        log = run_episode(world, np.array(job.start), ctl, np.random.default_rng(job.noise_seed), laser, robot, settings)
        wins += log.outcome == "success"
    return wins


def main(path: str) -> None:
    data = Table(pl.read_parquet(path))
    ctx = SimpleContext()
    sets = {}
    for terms_id, ope_id in (("perception_plus_terms", "perception_plus"), ("perception_terms", "perception")):
        reg = narmax_regressors({"data": data}, RegressorsParams(**stage_params(terms_id)), ctx)
        sets[ope_id] = models_from_table(narmax_ope({"regressors": reg}, OpeParams(**stage_params(ope_id)), ctx)["model"])
        if ope_id == "perception_plus":
            plus_reg = reg
    c, o = plus_reg.meta["candidates"], ["d", "alpha", "beta"]
    search = FreeRunScorer(r_factor(plus_reg.df, [*c, *o], 50_000), c, o, plus_reg.df.height,
                              training_segments(plus_reg.df, c, o, plus_reg.meta["functions"]),
                              functions_meta(plus_reg.meta))  # fmt: skip
    sets["true structure, LS"] = search.fit(TRUE)
    dt = EpisodeSettings().dt
    sets["exact kinematics"] = {o: m.with_coefficients(c) for (o, m), c in zip(
        search.fit(TRUE).items(), ([1.0, -dt], [1.0, dt, dt], [1.0, -dt]), strict=True)}
    print(f"{'perception models':22s} {'sim. error':>10s} {'blind':>6s} {'+ rule':>7s}   (successes of 23)")
    for name, models in sets.items():
        err = search.error(models) if name != "perception" else float("nan")
        print(f"{name:22s} {err:10.3f} {blind_successes(models, False):6d} {blind_successes(models, True):7d}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/explore.parquet")
