"""The batched simulator gives, episode by episode, the bytes of the per-episode reference.

Every case plans one stage's jobs, runs them with :func:`simulate_episode` (one episode at a
time, the reference) and with :func:`simulate_batch` (all together, in batches of several
sizes), and compares every array of every episode's log bit for bit, and the MCAP files byte
for byte: the scans' noise comes from each episode's own stream in the same order.
"""

from dataclasses import fields

import numpy as np
import pytest

from plugins.excitation import ExcitationSpec
from plugins.laser.coarse import CoarseCoding
from plugins.narmax.model import Model
from plugins.narmax.stages import models_to_table
from plugins.narmax.validation.domain import fit_domain
from plugins.scitos.episode import EpisodeSettings
from plugins.scitos.episode_set import (
    ControllerSpec,
    Excitation,
    batches,
    plan_jobs,
    simulate_batch,
    simulate_episode,
)
from plugins.scitos.laser import LaserSpec, cast_rays, cast_rays_batch, scan, scan_batch
from plugins.scitos.robot import RobotSpec
from plugins.scitos.world import load_world

FNS = {"s": "v*sin(alpha)/d", "c": "v*cos(alpha)"}


def _table4(k: float = 10.0, domain: bool = True):
    """Table 4's law, omega with a recorded domain of views near the door's axis."""
    rng = np.random.default_rng(0)
    meta = {"domain": fit_domain(rng.uniform(-0.3, 0.3, size=(400, 2)), ["beta(k)", "alpha(k)"]).to_meta()}
    return models_to_table(
        [Model("v", ("d(k)",), [1.0 / k]),
         Model("omega", ("beta(k)", "alpha(k)"), [0.5, -0.25], meta=meta if domain else {})],
        meta={"inputs": ["d", "alpha", "beta"]},
    )


def _lagged():
    """Controller models with lags, a product and a constant: the history and broadcasting paths."""
    return models_to_table(
        [Model("v", ("1", "d(k)", "v(k-1)", "d(k)*d(k-1)"), [0.05, 0.02, 0.5, 0.001]),
         Model("omega", ("beta(k)", "alpha(k-1)", "omega(k-2)"), [0.5, -0.2, 0.1])],
    )


def _perception(functions: bool):
    """Blind perception models: with candidate functions (the unicycle's) or linear ones."""
    if functions:
        meta = {"functions": FNS}
        models = [Model("d", ("d(k-1)", "c(k-1)"), [1.0, -0.25], meta=meta),
                  Model("alpha", ("alpha(k-1)", "omega(k-1)", "s(k-1)"), [1.0, 0.25, 0.25], meta=meta),
                  Model("beta", ("beta(k-1)", "s(k-1)"), [1.0, -0.25], meta=meta)]
    else:
        models = [Model("d", ("d(k-1)", "v(k-1)"), [1.0, -0.25]),
                  Model("alpha", ("alpha(k-1)", "omega(k-1)"), [1.0, 0.25]),
                  Model("beta", ("beta(k-1)",), [1.0])]
    return models_to_table(models)


def _coarse():
    """Table 1's shape: omega from coarse-coded sectors, v hard-wired."""
    return models_to_table(Model("omega", ("u3(k)", "u9(k)", "u6(k-1)"), np.array([0.2, -0.2, 0.01])))


CASES = {
    "hardwired": dict(controller=ControllerSpec("hardwired")),
    "model_domain_two_doors": dict(controller=ControllerSpec("model", (_table4(),), 0.1), scenario="two_doors"),
    "model_region_b": dict(controller=ControllerSpec("model", (_table4(),)), region="B"),
    "lagged_noise": dict(controller=ControllerSpec("model", (_lagged(),)),
                         settings=EpisodeSettings(command_noise=(0.03, 0.15), max_time=30)),
    "blind": dict(controller=ControllerSpec("blind", (_table4(40.0, domain=False), _perception(False))),
                  settings=EpisodeSettings(max_time=20)),
    "blind_functions_latched": dict(
        controller=ControllerSpec("blind", (_table4(), _perception(True)), 0.1, blind_door_passed=True,
                                  blind_door_latched=True)),
    "coarse_min": dict(controller=ControllerSpec("model", (_coarse(),), coding=CoarseCoding(statistic="min"))),
    "excitation_stop": dict(
        controller=ControllerSpec("hardwired"), settings=EpisodeSettings(stop_distance=0.05),
        excitation=Excitation(ExcitationSpec("gaussian", (0.1, 0.45), (0.0, 1.0)), 31)),
    "laser_rate_resolution": dict(controller=ControllerSpec("hardwired"),
                                  laser=LaserSpec(rate_hz=10.0, resolution=0.001)),
    "wide_laser": dict(controller=ControllerSpec("model", (_table4(),)),
                       laser=LaserSpec.from_fov(360, 360.0, noise=0.02)),
}


def _jobs(case: dict, files_dir, episodes: int = 7):
    scenario = case.get("scenario", "door")
    world = load_world(scenario)
    return plan_jobs(world, scenario, None, case.get("region", "A"), episodes, 4, case["controller"],
                     case.get("laser", LaserSpec()), RobotSpec(), case.get("settings", EpisodeSettings()),
                     files_dir, case.get("excitation"))


def _same(a, b) -> bool:
    """Bit equality of two log values (arrays by their bytes, NaN included)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if hasattr(a, "__dataclass_fields__"):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))
    if isinstance(a, list) and a and isinstance(a[0], np.ndarray):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


FAST = ("model_domain_two_doors", "blind_functions_latched")  # the rest run with -m slow too


@pytest.mark.parametrize("name", [n if n in FAST else pytest.param(n, marks=pytest.mark.slow) for n in CASES])
def test_batched_episodes_are_the_per_episode_runs_bit_for_bit(name, tmp_path):
    case = CASES[name]
    (tmp_path / "ref").mkdir()
    ref = [simulate_episode(j) for j in _jobs(case, tmp_path / "ref")]
    for size in (7, 3):
        out_dir = tmp_path / f"batch{size}"
        out_dir.mkdir()
        jobs = _jobs(case, out_dir)
        got = [r for batch in batches(jobs, size) for r in simulate_batch(batch)]
        assert [r.episode for r in got] == [r.episode for r in ref]
        for a, b in zip(ref, got, strict=True):
            for f in fields(a.log):
                assert _same(getattr(a.log, f.name), getattr(b.log, f.name)), (name, size, a.episode, f.name)
            if a.mcap_path:
                assert (tmp_path / "ref" / f"episode_{a.episode:03d}.mcap").read_bytes() == \
                    (out_dir / f"episode_{a.episode:03d}.mcap").read_bytes()


@pytest.mark.slow
def test_the_cases_cover_every_way_an_episode_ends_and_a_batch_drops_it(tmp_path):
    seen = set()
    for name in ("hardwired", "model_region_b", "lagged_noise", "blind", "excitation_stop"):
        seen |= {simulate_episode(j).log.outcome for j in _jobs(CASES[name], None)}
    assert {"success", "stopped"} <= seen and seen & {"collision", "missed", "timeout"}


def test_batched_ray_casting_and_scans_are_the_single_pose_ones():
    world = load_world("two_doors")
    laser = LaserSpec(resolution=0.001)
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-1, 1, 9), rng.uniform(-3, 1, 9), rng.uniform(-np.pi, np.pi, 9)])
    rays = cast_rays_batch(world.segments, poses[:, 0], poses[:, 1], poses[:, 2], laser.angles)
    for i, p in enumerate(poses):
        assert rays[i].tobytes() == cast_rays(world.segments, *p, laser.angles).tobytes()
    one = [np.random.default_rng(s) for s in range(9)]
    many = [np.random.default_rng(s) for s in range(9)]
    batch = scan_batch(world.segments, poses, laser, many)
    for i, p in enumerate(poses):
        assert batch[i].tobytes() == scan(world.segments, tuple(p), laser, one[i]).tobytes()
        assert one[i].random() == many[i].random()  # each stream advanced by the same draws


def test_batches_shrink_for_lasers_with_many_beams_and_keep_every_episode_in_order(tmp_path):
    from plugins.scitos.episode_set import BATCH_SIZE, batch_size

    settings = EpisodeSettings()
    assert batch_size(LaserSpec(), settings) == BATCH_SIZE  # the Hokuyo: every paper stage is one batch
    assert batch_size(LaserSpec(n_beams=100_000), settings) == 1  # 100,000 beams: one episode at a time
    assert 1 < batch_size(LaserSpec(n_beams=5_000), settings) < BATCH_SIZE
    jobs = _jobs(CASES["hardwired"], None, episodes=5)
    assert [j.episode for b in batches(jobs, 2) for j in b] == list(range(5))
    assert [len(b) for b in batches(jobs, 2)] == [2, 2, 1]
