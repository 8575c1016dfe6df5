"""The main job end to end and the CLI's start-up: cold runs, warm rerun, `pipe --help`, `runs`, `dag`.

The cold run is timed twice on fresh caches, serial (``--jobs 1``) and with the stages side by
side (``--jobs N``, default one per core), and printed as a ratio. The warm rerun is timed as
users get it (replayed from the last run's record, ``pipeline/warm.py``) and on the full path
(``PIPE_NO_REPLAY=1``: every plugin loaded, every key computed), alternated.

Every command runs in a fresh process and is timed twice: wall time, and CPU time (user +
system of the child, from ``getrusage``), which a machine shared with other work inflates
much less than wall time. Baselines measured in the same run:

- the bare interpreter start (``python -c pass``): what no command can go below;
- ``pipe stages --json``: the CLI with every plugin imported, which bounds what loading a
  pipeline costs;
- with ``--against REF``, the same commands on git REF's tree (``git archive``, no checkout),
  alternated with this tree's so that both see the same load, and REF's warm reruns on a copy
  of this run's cache (REF's first run there rebuilds whatever its keys do not find).

Children read and write bytecode in a private ``PYTHONPYCACHEPREFIX`` (primed before timing),
as an installed package does, whatever ``PYTHONDONTWRITEBYTECODE`` says.
Targets on the quiet 2-core machine: cold <= 10 s, warm <= 0.6 s, ``pipe --help`` <= 0.3 s.

    python bench/bench_pipeline.py [--config configs/door_simplified.yaml] [--jobs 2] [--against main]
    python bench/bench_pipeline.py --quick --warm-cache DIR   # reuse a filled cache: no cold run
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"cold": 10.0, "warm": 0.6, "help": 0.3}


def child_env(tree: Path, pycache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    return {**env, "PYTHONPATH": str(tree), "PYTHONPYCACHEPREFIX": str(pycache)}


def timed(cmd: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds) of one run of ``cmd``; exits on failure."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed in {cwd}:\n{proc.stderr[-3000:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def export(ref: str) -> Path:
    """The tree of git ``ref`` in a temporary folder (``git archive``: no checkout, no git state)."""
    tree = Path(tempfile.mkdtemp(prefix="bench-ref-"))
    archive = subprocess.run(["git", "archive", ref], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return tree


class Tree:
    """One source tree under test: its commands, each timed in fresh processes."""

    def __init__(self, label: str, tree: Path, pycache: Path, config: str, cache: Path):
        self.label, self.tree, self.env = label, tree, child_env(tree, pycache)
        self.pipe = [sys.executable, "-m", "pipeline"]
        self.commands = {
            "bare": [sys.executable, "-c", "pass"],
            "help": [*self.pipe, "--help"],
            "runs": [*self.pipe, "runs", "--cache", str(cache), "--limit", "5"],
            "dag": [*self.pipe, "dag", config],
            "stages": [*self.pipe, "stages", "--json"],
            "warm": [*self.pipe, "run", config, "--cache", str(cache)],
            "warm_full": [*self.pipe, "run", config, "--cache", str(cache)],
        }
        self.envs = {"warm_full": {**self.env, "PIPE_NO_REPLAY": "1"}}
        self.times: dict[str, list[tuple[float, float]]] = {name: [] for name in self.commands}

    def run(self, name: str) -> tuple[float, float]:
        result = timed(self.commands[name], self.tree, self.envs.get(name, self.env))
        self.times[name].append(result)
        return result

    def best(self, name: str) -> tuple[float, float]:
        """Start-up commands: the fastest run (wall and CPU each); the warm rerun: the median."""
        runs = self.times[name]
        pick = (lambda xs: sorted(xs)[len(xs) // 2]) if name.startswith("warm") else min
        return pick([w for w, _ in runs]), pick([c for _, c in runs])


def verify_seconds(cache: Path) -> float:
    """Seconds to check every entry of ``cache`` against its manifest (``pipe cache verify``'s work)."""
    sys.path.insert(0, str(ROOT))
    from pipeline.cache import Cache

    store = Cache(cache)
    t0 = time.perf_counter()
    damaged = [k for k in store.entry_keys() if store.verify(k)]
    if damaged:
        sys.exit(f"damaged entries after a clean run: {damaged}")
    return time.perf_counter() - t0


def report(trees: list[Tree], cold: dict[str, tuple[float, float]] | None) -> None:
    ours = trees[0]
    bare_wall, bare_cpu = ours.best("bare")
    header = f"{'':34s}{'wall s':>8s}{'cpu s':>8s}{'target':>8s}{'x bare':>8s}"
    if len(trees) > 1:
        header += f"{trees[1].label + ' wall':>16s}{'cpu':>7s}{'x wall':>8s}{'x cpu':>7s}"
    print(header)
    if cold is not None:  # REF's first run rebuilds only what its keys miss: not a cold run, printed apart
        for label, (wall, cpu) in cold.items():
            target = f"{TARGETS['cold']:8.1f}" if label != "serial" else " " * 8
            print(f"{'cold run, ' + label:34s}{wall:8.2f}{cpu:8.2f}{target}")
    labels = {"bare": "python -c pass (baseline)", "help": "pipe --help", "runs": "pipe runs",
              "dag": "pipe dag CONFIG", "stages": "pipe stages --json (every plugin)",
              "warm": "warm rerun (all hits, median)", "warm_full": "warm, full path (PIPE_NO_REPLAY)"}
    for name, label in labels.items():
        wall, cpu = ours.best(name)
        target = f"{TARGETS[name]:8.1f}" if name in TARGETS else " " * 8
        line = f"{label:34s}{wall:8.2f}{cpu:8.2f}{target}{wall / bare_wall:8.1f}"
        if len(trees) > 1:
            rw, rc = trees[1].best(name)
            line += f"{rw:16.2f}{rc:7.2f}{wall / rw:8.2f}{cpu / rc:7.2f}"
        print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="configs/door_simplified.yaml")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="--jobs of the parallel cold run (default: one per core)")
    ap.add_argument("--repeat", type=int, default=5, help="runs of each command (start-up: fastest; warm: median)")
    ap.add_argument("--quick", action="store_true", help="3 runs of each command")
    ap.add_argument("--against", metavar="REF", help="also time git REF's tree (e.g. main), alternated")
    ap.add_argument("--warm-cache", metavar="DIR", type=Path,
                    help="a cache the config already filled: no cold run, and the folder is kept")
    args = ap.parse_args()
    repeat = 3 if args.quick else args.repeat
    scratch = Path(tempfile.mkdtemp(prefix="bench-pipeline-"))
    cache = args.warm_cache.resolve() if args.warm_cache else scratch / "cache"
    config = str((ROOT / args.config).resolve())
    trees = [Tree("this tree", ROOT, scratch / "pycache", config, cache)]
    ref_first = None
    try:
        if args.against:
            ref_cache = scratch / "ref-cache"
            trees.append(Tree(args.against, export(args.against), scratch / "pycache-ref", config, ref_cache))
        for t in trees:  # prime the bytecode caches
            t.run("stages")
            t.times["stages"].clear()
        cold = None
        if args.warm_cache is None:  # serial on a cache of its own, then parallel on the one kept
            ours = trees[0]
            serial_cmd = [*ours.pipe, "run", config, "--cache", str(scratch / "cache-serial"), "--jobs", "1"]
            cold = {"serial": timed(serial_cmd, ROOT, ours.env),
                    f"--jobs {args.jobs}": timed([*ours.commands["warm"], "--jobs", str(args.jobs)], ROOT, ours.env)}
        if args.against:
            shutil.copytree(cache, ref_cache, symlinks=True, ignore=shutil.ignore_patterns("locks", "tmp"))
            ref_first = trees[1].run("warm")  # rebuilds what REF's keys miss, if anything
            trees[1].times["warm"].clear()
        for _ in range(repeat):
            for name in trees[0].commands:
                for t in trees:
                    t.run(name)
        verify = min(verify_seconds(cache) for _ in range(3))
    finally:
        for t in trees[1:]:
            shutil.rmtree(t.tree, ignore_errors=True)
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"config: {args.config}  cold --jobs {args.jobs}  runs per command: {repeat}  "
          f"load average: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    report(trees, cold)
    warm_wall = trees[0].best("warm")[0]
    if cold is not None:
        (serial_wall, serial_cpu), (parallel_wall, parallel_cpu) = cold.values()
        print(f"cold, parallel / serial: wall {parallel_wall / serial_wall:.2f}x, cpu {parallel_cpu / serial_cpu:.2f}x "
              f"(cpu of the driver only: workers are not its waited-for children)")
        print(f"warm / cold: {warm_wall / parallel_wall:.3f}")
    full_wall = trees[0].best("warm_full")[0]
    print(f"warm rerun, replay / full path: {warm_wall / full_wall:.2f}x")
    print(f"verifying every entry's content hashes in full (pipe cache verify): {verify:6.3f} s "
          f"({verify / warm_wall:.0%} of the warm rerun's wall time)")
    if ref_first is not None:
        print(f"{trees[1].label}'s first run on a copy of this cache (rebuilds what its keys miss): "
              f"{ref_first[0]:.2f} s wall, {ref_first[1]:.2f} s CPU")


if __name__ == "__main__":
    main()
