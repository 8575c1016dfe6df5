"""The identification chain at three archive sizes: wall time and peak memory of driver and workers.

scitos.simulate -> ingest.mcap -> laser.coarse_code -> narmax.regressors -> narmax.ope (TSQR).
The simulator runs once, for the smallest size (``--simulate``, default that size); the
archives of 200, 800 and 3,200 episodes (``--quick``: 50, 200, 800) are folders of hard links
to those MCAP logs under new names, cycled, so the chain from ingest on sees that many
episodes without the machine simulating them all (its cost depends on the scans, not on
their being distinct). Each archive is run three ways, each ``--force scans`` (the whole
chain reruns): ``--jobs 2``, serial and ``--executor dask`` with 2 workers.

Memory is sampled every 20 ms with psutil over ``pipe run`` and all its descendants (pool
workers, the Dask nanny and workers); the driver's exact peak is its own ``ru_maxrss``,
which the run summary reports as ``peak_rss_mb``. Ratios printed, all from this run:

- driver peak, largest / smallest archive (target <= 1.3x);
- chain time per episode, largest / smallest (linear: about 1x);
- Dask / ``--jobs 2`` chain time at each size (target <= 1.2x);
- the bytes the driver process wrote (``write_chars`` of ``/proc/PID/io``, sampled): with
  partitioned outputs moved into entries as their parts and large lazy outputs written as
  parts by workers, only manifests, the history and the summary (target: no rows copied).

    python bench/bench_scale.py [--quick] [--sizes 200 800 3200] [--keep DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
SIMULATE = """name: simulate
plugins: [plugins.scitos.plugin, plugins.narmax.plugin]
stages:
  - {{id: runs, uses: scitos.simulate,
     with: {{scenario: door, region: A, episodes: {episodes}, seed: 1, plot: false}}}}
"""
CONFIG = """name: scale
plugins: [plugins.ingest.plugin, plugins.laser.plugin, plugins.narmax.plugin]
stages:
  - {{id: scans, uses: ingest.mcap, with: {{path: {archive}}}}}
  - {{id: sectors, uses: laser.coarse_code, inputs: [scans],
     with: {{sectors: 11, range_max: 4.0, drop_ranges: true}}}}
  - {{id: terms, uses: narmax.regressors, inputs: [sectors],
     with: {{inputs: [u1, u2, u3, u4, u5, u6, u7, u8, u9, u10, u11], output: omega, degree: 2}}}}
  - {{id: model, uses: narmax.ope, inputs: [terms], with: {{algorithm: tsqr, criterion: bic, max_terms: 78}}}}
"""
MODES = {  # name -> extra arguments of `pipe run`; all rerun the whole chain
    "jobs2": ["--jobs", "2", "--force", "scans"],
    "serial": ["--jobs", "1", "--force", "scans"],
    "dask2": ["--jobs", "2", "--executor", "dask", "--force", "scans"],
}
CHAIN = ("scans", "sectors", "terms", "model")



class Sampler(threading.Thread):
    """Peak RSS of a process and of each of its descendants, sampled until ``stop``."""

    def __init__(self, pid: int, period: float = 0.02):
        super().__init__(daemon=True)
        self.root, self.period = psutil.Process(pid), period
        self.peaks: dict[int, int] = {}
        self.written = 0  # bytes the driver itself wrote (write(2) calls: files, pipes), last sample
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.is_set():
            try:
                procs = [self.root, *self.root.children(recursive=True)]
            except psutil.NoSuchProcess:
                return
            for p in procs:
                with contextlib.suppress(psutil.NoSuchProcess):
                    self.peaks[p.pid] = max(self.peaks.get(p.pid, 0), p.memory_info().rss)
            with contextlib.suppress(psutil.NoSuchProcess):
                self.written = self.root.io_counters().write_chars
            time.sleep(self.period)


def run_mode(cfg: Path, args: list[str]) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PIPE_NO_BUILTINS": "1"}
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "pipeline", "run", str(cfg), "--json", *args],
                            cwd=cfg.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    sampler = Sampler(proc.pid)
    sampler.start()
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    sampler.halt.set()
    sampler.join()
    if proc.returncode != 0:
        sys.exit(f"pipe run {' '.join(args)} failed:\n{err.decode()[-2000:]}")
    summary = json.loads(out)
    stages = {s["id"]: s for s in summary["stages"]}
    workers = [v for pid, v in sampler.peaks.items() if pid != proc.pid]
    return {
        "wall": wall,
        "chain": sum(stages[s]["seconds"] for s in CHAIN),
        "scans": stages["scans"]["outputs"]["scans"]["rows"],
        "driver_mb": summary.get("peak_rss_mb") or sampler.peaks.get(proc.pid, 0) / 2**20,
        "workers_mb": sorted((w / 2**20 for w in workers), reverse=True),
        "stage_s": {s: stages[s]["seconds"] for s in CHAIN},
        "driver_written_mb": sampler.written / 2**20,
    }


def project(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pyproject.toml").touch()
    cfg = folder / "pipe.yaml"
    cfg.write_text(text)
    return cfg


def simulate(folder: Path, episodes: int) -> list[Path]:
    """Simulate ``episodes`` episodes once; the MCAP logs, in order."""
    t0 = time.perf_counter()
    cfg = project(folder, SIMULATE.format(episodes=episodes))
    env = {**os.environ, "PYTHONPATH": str(ROOT), "PIPE_NO_BUILTINS": "1"}
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", str(cfg), "--jobs", "2", "--json"],
                          cwd=folder, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"simulation failed:\n{proc.stderr[-2000:]}")
    key = json.loads(proc.stdout)["stages"][0]["key"]
    logs = sorted((folder / "datasets" / "cache" / "objects" / key[:2] / key).rglob("*.mcap"))
    print(f"simulated {episodes} episodes ({len(logs)} logs) in {time.perf_counter() - t0:.1f} s", flush=True)
    return logs


def make_archive(folder: Path, logs: list[Path], episodes: int) -> Path:
    """``episodes`` MCAP files in ``folder``: hard links to ``logs``, cycled, under new names."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(episodes):
        target = folder / f"episode-{i:06d}.mcap"
        if not target.exists():
            os.link(logs[i % len(logs)], target)
    return folder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="50, 200 and 800 episodes")
    ap.add_argument("--simulate", type=int, help="episodes to simulate (default: the smallest size)")
    ap.add_argument("--sizes", type=int, nargs="+", help="episode counts (default 200 800 3200)")
    ap.add_argument("--modes", nargs="+", choices=list(MODES), default=list(MODES))
    ap.add_argument("--keep", type=Path, help="keep the projects (and caches) in this folder")
    args = ap.parse_args()
    sizes = args.sizes or ([50, 200, 800] if args.quick else [200, 800, 3200])
    base = args.keep or Path(tempfile.mkdtemp(prefix="bench-scale-"))
    modes = [m for m in MODES if m in args.modes]
    results: dict[tuple[int, str], dict] = {}
    try:
        logs = simulate(base / "simulated", args.simulate or sizes[0])
        for n in sizes:
            folder = base / f"episodes-{n}"
            archive = make_archive(folder / "archive", logs, n)
            cfg = project(folder, CONFIG.format(archive=archive))
            for mode in modes:
                r = results[(n, mode)] = run_mode(cfg, MODES[mode])
                top = ", ".join(f"{w:.0f}" for w in r["workers_mb"][:4])
                print(f"{n:6d} episodes {r['scans']:8d} scans  {mode:7s} wall {r['wall']:7.1f} s  "
                      f"chain {r['chain']:7.2f} s  driver {r['driver_mb']:6.0f} MB  workers [{top}] MB  "
                      f"driver wrote {r['driver_written_mb']:7.1f} MB", flush=True)
                print("        stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in r["stage_s"].items()))
    finally:
        if args.keep is None:
            shutil.rmtree(base, ignore_errors=True)
    small, large = sizes[0], sizes[-1]
    print(f"\nratios, {large} vs {small} episodes:")
    for mode in modes:
        a, b = results[(small, mode)], results[(large, mode)]
        per_a, per_b = a["chain"] / small, b["chain"] / large
        print(f"  {mode:7s} driver peak {b['driver_mb'] / a['driver_mb']:5.2f}x (target <= 1.3)   "
              f"chain time per episode {per_b / per_a:5.2f}x (linear: 1)   "
              f"driver wrote {b['driver_written_mb']:.1f} MB at {large} episodes (target: 0 rows; "
              "manifests, history and the summary remain)")
    if "dask2" in modes and "jobs2" in modes:
        for n in sizes:
            ratio = results[(n, "dask2")]["chain"] / results[(n, "jobs2")]["chain"]
            wall = results[(n, "dask2")]["wall"] / results[(n, "jobs2")]["wall"]
            print(f"  dask / --jobs 2 at {n} episodes: chain {ratio:5.2f}x (target <= 1.2), wall {wall:5.2f}x")


if __name__ == "__main__":
    main()
