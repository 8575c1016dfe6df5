"""Benchmark of the Scitos simulator: episodes/s, scans/s, ray casting, process scaling.

    /work/venv/bin/python bench/bench_simulator.py [--quick]

Prints, for 23 region-A episodes of the hard-wired controller (the paper's
training set), the wall time with MCAP logging on and off, episodes/s and
scans/s, the share of the time spent in ray casting and door detection, the
speed-up of the vectorised ray caster over a per-beam Python loop (the
baseline, measured in the same run on a subset of beams), the cost of
writing the 23 MCAP logs with our CDR encoder against mcap-ros2-support's
dict encoder (the baseline, same logs, same run), and the scaling with 1 vs
2 worker processes (concurrent.futures).

Then the batched simulator (``simulate_batch``: a stage's episodes advance
together) against the per-episode loop (``simulate_episode``, the baseline),
same jobs, same run, with MCAP logs as a stage writes them, on the main job's
six ``scitos.simulate`` shapes (the hard-wired training and check runs, the
identified-model runs with a recorded domain, the optimised law with
``v_equilibrium`` twice, the two-door runs). ``--batch-only`` prints only that.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plugins.laser.door import detect_doors  # noqa: E402
from plugins.narmax.model import Model  # noqa: E402
from plugins.narmax.stages import models_to_table  # noqa: E402
from plugins.narmax.validation.domain import fit_domain  # noqa: E402
from plugins.scitos.episode import EpisodeSettings, run_episode  # noqa: E402
from plugins.scitos.episode_set import (  # noqa: E402
    ControllerSpec,
    plan_jobs,
    simulate_batch,
    simulate_episode,
)
from plugins.scitos.laser import LaserSpec, cast_rays, scan  # noqa: E402
from plugins.scitos.mcap_log import write_episode_mcap, write_episode_mcap_ros2  # noqa: E402
from plugins.scitos.robot import RobotSpec  # noqa: E402
from plugins.scitos.world import load_world  # noqa: E402


def python_loop_cast(segments, x, y, theta, angles):
    """Baseline: the textbook ray caster, one beam and one segment at a time."""
    out = []
    for a in angles:
        ux, uy = math.cos(theta + a), math.sin(theta + a)
        best = math.inf
        for x1, y1, x2, y2 in segments:
            ex, ey = x2 - x1, y2 - y1
            den = ux * ey - uy * ex
            if abs(den) < 1e-12:
                continue
            px, py = x1 - x, y1 - y
            t = (px * ey - py * ex) / den
            s = (px * uy - py * ux) / den
            if t > 0 and 0 <= s <= 1 and t < best:
                best = t
        out.append(best)
    return np.array(out)


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), result


def _model_table(train_results) -> object:
    """Table 4's law with omega's domain fitted to the hard-wired runs' (beta, alpha): a stand-in identified model."""
    feats = np.concatenate([r.log.features for r in train_results])
    domain = fit_domain(feats[:, [2, 1]], ["beta(k)", "alpha(k)"]).to_meta()
    return models_to_table(
        [Model("v", ("d(k)",), [0.1]), Model("omega", ("beta(k)", "alpha(k)"), [0.5, -0.25], meta={"domain": domain})],
        meta={"inputs": ["d", "alpha", "beta"]},
    )


def bench_batched(repeat: int) -> None:
    """The main job's simulate stages: per-episode loop (baseline) vs the batched simulator, MCAP logs on."""
    laser, robot, settings = LaserSpec(), RobotSpec(), EpisodeSettings()
    hw = ControllerSpec("hardwired")
    train = [simulate_episode(j) for j in plan_jobs(load_world("door"), "door", None, "A", 23, 0, hw, laser, robot,
                                                        settings, None)]
    table = _model_table(train)
    stages = [  # (name, scenario, episodes, seed, controller)
        ("train_runs", "door", 23, 0, hw),
        ("check_runs", "door", 20, 2, hw),
        ("model_runs", "door", 23, 3, ControllerSpec("model", (table,))),
        ("optimised_runs", "door", 32, 4, ControllerSpec("model", (table,), 0.1)),
        ("paper_k_runs", "door", 32, 4, ControllerSpec("model", (table,), 0.1)),
        ("two_doors", "two_doors", 20, 5, ControllerSpec("model", (table,), 0.1)),
    ]
    total = {"per-episode": 0.0, "batched": 0.0}
    print("main job's simulate stages, MCAP logs on: per-episode loop (baseline) vs batched")
    for name, scenario, n, seed, spec in stages:
        world = load_world(scenario)
        with tempfile.TemporaryDirectory() as tmp:
            jobs = plan_jobs(world, scenario, None, "A", n, seed, spec, laser, robot, settings, Path(tmp))
            t_ref, ref = best_of(lambda: [simulate_episode(j) for j in jobs], repeat)  # noqa: B023
            t_bat, got = best_of(lambda: simulate_batch(tuple(jobs)), repeat)  # noqa: B023
        same = all(a.log.t.tobytes() == b.log.t.tobytes() and a.log.cmd.tobytes() == b.log.cmd.tobytes()
                   for a, b in zip(ref, got, strict=True))
        total["per-episode"] += t_ref
        total["batched"] += t_bat
        print(f"  {name:15s} {n:3d} episodes: per-episode {t_ref:6.3f} s, batched {t_bat:6.3f} s "
              f"-> {t_ref / t_bat:4.2f}x{'' if same else '  (RESULTS DIFFER)'}")
    print(f"  all six        : per-episode {total['per-episode']:6.3f} s, batched {total['batched']:6.3f} s "
          f"-> {total['per-episode'] / total['batched']:4.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--batch-only", action="store_true", help="only the batched vs per-episode comparison")
    args = ap.parse_args()
    repeat = 1 if args.quick else 3
    if args.batch_only:
        bench_batched(repeat)
        return

    world = load_world("door")
    laser, robot, settings = LaserSpec(), RobotSpec(), EpisodeSettings()
    spec = ControllerSpec("hardwired")

    def run(files_dir):
        jobs = plan_jobs(world, "door", None, "A", 23, 0, spec, laser, robot, settings, files_dir)
        return [simulate_episode(j) for j in jobs]

    t_nolog, results = best_of(lambda: run(None), repeat)
    with tempfile.TemporaryDirectory() as tmp:
        t_log, _ = best_of(lambda: run(Path(tmp)), repeat)
    scans = sum(r.log.t.size for r in results)
    ok = sum(r.log.outcome == "success" for r in results)
    print(f"23 episodes (hard-wired, region A): {ok}/23 through, {scans} scans")
    print(
        f"  no logging : {t_nolog:.3f} s  {23 / t_nolog:7.1f} episodes/s  {scans / t_nolog:8.0f} scans/s"
    )
    print(
        f"  MCAP logs  : {t_log:.3f} s  {23 / t_log:7.1f} episodes/s  {scans / t_log:8.0f} scans/s"
    )

    print(
        f"  logging    : {1e3 * (t_log - t_nolog) / 23:.1f} ms per episode "
        f"({100 * (t_log - t_nolog) / t_log:.0f}% of the run with logs)"
    )

    # the MCAP writers alone, on the same episode logs (scans kept)
    jobs = plan_jobs(world, "door", None, "A", 23, 0, spec, laser, robot, settings, None)
    logs = [
        run_episode(
            world,
            np.array(j.start),
            spec.build(laser),
            np.random.default_rng(j.noise_seed),
            laser,
            robot,
            settings,
        )
        for j in jobs
    ]
    with tempfile.TemporaryDirectory() as tmp:

        def write_all(writer):
            return [
                writer(Path(tmp) / f"e{i}.mcap", lg, laser, settings.dt, i)
                for i, lg in enumerate(logs)
            ]

        t_ours, _ = best_of(lambda: write_all(write_episode_mcap), repeat)
        t_ref, _ = best_of(lambda: write_all(write_episode_mcap_ros2), 1)
    print(
        f"MCAP writing, 23 episodes: ours (struct/numpy CDR + mcap) {1e3 * t_ours:.0f} ms "
        f"({1e3 * t_ours / 23:.1f} ms/episode), mcap-ros2-support {1e3 * t_ref:.0f} ms "
        f"({1e3 * t_ref / 23:.1f} ms/episode) -> {t_ref / t_ours:.1f}x"
    )

    # shares of the per-scan work, measured on the poses the episodes visited
    poses = np.concatenate([r.log.pose for r in results])[:: 4 if args.quick else 1]
    rng = np.random.default_rng(0)
    t_cast, ranges = best_of(
        lambda: [scan(world.segments, tuple(p), laser, rng) for p in poses], repeat
    )
    t_det, _ = best_of(
        lambda: [
            detect_doors(
                r,
                laser.angle_min,
                laser.angle_increment,
                laser.range_max,
                range_min=laser.range_min,
            )
            for r in ranges
        ],
        repeat,
    )
    per_scan = t_nolog / scans
    print(
        f"  per scan   : {1e6 * per_scan:.0f} us total; ray casting {1e6 * t_cast / len(poses):.0f} us "
        f"({100 * t_cast / len(poses) / per_scan:.0f}%), door detection {1e6 * t_det / len(poses):.0f} us "
        f"({100 * t_det / len(poses) / per_scan:.0f}%)"
    )
    t_batch, _ = best_of(
        lambda: detect_doors(
            np.stack(ranges), laser.angle_min, laser.angle_increment, laser.range_max
        ),
        repeat,
    )
    print(
        f"  door detection batched over {len(ranges)} scans: {1e6 * t_batch / len(ranges):.0f} us/scan"
    )

    # baseline: per-beam Python loop on a subset of beams
    sub = laser.angles[::11]
    p = tuple(poses[0])
    t_loop, ref = best_of(lambda: python_loop_cast(world.segments, *p, sub), repeat)
    t_vec, got = best_of(lambda: cast_rays(world.segments, *p, sub), max(repeat, 5))
    assert np.allclose(ref, got, equal_nan=True)
    t_full, _ = best_of(lambda: cast_rays(world.segments, *p, laser.angles), max(repeat, 5))
    print(
        f"ray casting, {sub.size} beams: Python loop {1e6 * t_loop:.0f} us, vectorised {1e6 * t_vec:.0f} us "
        f"-> {t_loop / t_vec:.0f}x; all 682 beams vectorised {1e6 * t_full:.0f} us "
        f"({t_loop / sub.size * 682 / t_full:.0f}x the loop's extrapolated cost)"
    )

    # scaling with worker processes
    jobs = plan_jobs(world, "door", None, "A", 23, 0, spec, laser, robot, settings, None)
    walls = {}
    for workers in (1, 2):
        with ProcessPoolExecutor(workers) as pool:
            list(pool.map(simulate_episode, jobs[:workers]))  # warm the workers up (imports)
            t0 = time.perf_counter()
            list(pool.map(simulate_episode, jobs))
            walls[workers] = time.perf_counter() - t0
        print(
            f"process pool, {workers} worker(s): {walls[workers]:.3f} s ({23 / walls[workers]:.1f} episodes/s)"
        )
    print(f"speed-up 2 vs 1 workers: {walls[1] / walls[2]:.2f}x")
    bench_batched(repeat)


if __name__ == "__main__":
    main()
