"""Benchmark of other lasers: door detection and simulation cost against the Hokuyo baseline.

    python bench/bench_lasers.py [--quick]

Prints, as ratios to the paper's 682-beam Hokuyo measured in the same run
(the machine is shared and noisy: compare ratios, not seconds):

- ``detect_doors`` on a batch of region-A scans and scan by scan (the closed
  loop's path) for 1,081 beams over 270 degrees and 720 over 360 degrees (a
  full circle runs a second pass for doors across its seam);
- closed-loop episodes of the hard-wired controller with those lasers, at one
  scan per control tick and publishing at 40 Hz (ten scans cast per tick).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plugins.laser.door import detect_doors  # noqa: E402
from plugins.scitos.controllers import ModelController  # noqa: E402
from plugins.scitos.episode import EpisodeSettings, run_episode  # noqa: E402
from plugins.scitos.laser import LaserSpec, scan  # noqa: E402
from plugins.scitos.robot import RobotSpec  # noqa: E402
from plugins.scitos.world import load_world  # noqa: E402

LASERS = {
    "hokuyo 682 / 240 (baseline)": LaserSpec(),
    "1081 / 270": LaserSpec.from_fov(1081, 270.0),
    "720 / 360": LaserSpec.from_fov(720, 360.0),
}


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def detection(n_scans: int, repeats: int) -> None:
    world = load_world("door")
    poses = world.regions["A"].sample(np.random.default_rng(0), n_scans)
    base_batch = base_single = None
    print(f"detect_doors, {n_scans} region-A scans (time per scan / the Hokuyo's):")
    for name, spec in LASERS.items():
        rng = np.random.default_rng(1)
        scans = np.stack([scan(world.segments, p, spec, rng) for p in poses])
        geo = (spec.angle_min, spec.angle_increment, spec.range_max)
        batch = best_of(lambda s=scans, g=geo: detect_doors(s, *g), repeats)
        single = best_of(lambda s=scans, g=geo: [detect_doors(r, *g) for r in s[:200]], repeats)
        base_batch, base_single = base_batch or batch, base_single or single
        print(f"  {name:28s} batch {batch / base_batch:5.2f}x   single {single / base_single:5.2f}x"
              f"   ({1e6 * batch / n_scans:.0f} us/scan batch)")


def episodes(n: int, repeats: int) -> None:
    world = load_world("door")
    starts = world.regions["A"].sample(np.random.default_rng(2), n)
    base = None
    print(f"closed loop, {n} hard-wired region-A episodes (time / the Hokuyo at one scan per tick):")
    for name, spec in LASERS.items():
        for rate in (None, 40.0):
            laser = dataclasses.replace(spec, rate_hz=rate)

            def run(laser=laser):
                for i, s in enumerate(starts):
                    run_episode(world, s, ModelController(laser), np.random.default_rng(i), laser,
                                RobotSpec(), EpisodeSettings())

            t = best_of(run, repeats)
            base = base or t
            label = "per tick" if rate is None else "40 Hz"
            print(f"  {name:28s} {label:8s} {t / base:5.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer scans and episodes")
    args = ap.parse_args()
    detection(500 if args.quick else 2000, 3)
    episodes(2 if args.quick else 6, 1 if args.quick else 2)


if __name__ == "__main__":
    main()
