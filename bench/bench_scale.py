"""The identification chain at three archive sizes: wall time and peak memory of driver and workers.

simulate -> ingest.mcap -> laser.coarse_code -> narmax.regressors -> narmax.ope (TSQR), over
200, 800 and 3,200 simulated episodes (``--quick``: 25, 100, 400), each run three ways:
``--jobs 2`` (cold: it also simulates), serial and ``--executor dask`` with 2 workers (both
``--force scans``: the simulated logs are reused, everything after them reruns).

Memory is sampled every 20 ms with psutil over ``pipe run`` and all its descendants (pool
workers, the Dask nanny and workers); the driver's exact peak is its own ``ru_maxrss``,
which the run summary reports as ``peak_rss_mb``. Ratios printed, all from this run:

- driver peak, largest / smallest archive (target <= 1.3x);
- chain time per episode, largest / smallest (linear: about 1x);
- Dask / ``--jobs 2`` chain time at each size (target <= 1.2x).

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
CONFIG = """name: scale
plugins: [plugins.scitos.plugin, plugins.ingest.plugin, plugins.laser.plugin, plugins.narmax.plugin]
stages:
  - {{id: runs, uses: scitos.simulate,
     with: {{scenario: door, region: A, episodes: {episodes}, seed: 1, plot: false}}}}
  - {{id: scans, uses: ingest.mcap, inputs: {{files: runs.logs}}}}
  - {{id: sectors, uses: laser.coarse_code, inputs: [scans],
     with: {{sectors: 11, range_max: 4.0, drop_ranges: true}}}}
  - {{id: terms, uses: narmax.regressors, inputs: [sectors],
     with: {{inputs: [u1, u2, u3, u4, u5, u6, u7, u8, u9, u10, u11], output: omega, degree: 2}}}}
  - {{id: model, uses: narmax.ope, inputs: [terms], with: {{algorithm: tsqr, criterion: bic, max_terms: 78}}}}
"""
MODES = {  # name -> extra arguments of `pipe run`; the first mode runs cold
    "jobs2": ["--jobs", "2"],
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
        "simulate": stages["runs"]["seconds"] if stages["runs"]["status"] == "run" else None,
        "scans": stages["scans"]["outputs"]["scans"]["rows"],
        "driver_mb": summary.get("peak_rss_mb") or sampler.peaks.get(proc.pid, 0) / 2**20,
        "workers_mb": sorted((w / 2**20 for w in workers), reverse=True),
        "stage_s": {s: stages[s]["seconds"] for s in CHAIN},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="25, 100 and 400 episodes")
    ap.add_argument("--sizes", type=int, nargs="+", help="episode counts (default 200 800 3200)")
    ap.add_argument("--modes", nargs="+", choices=list(MODES), default=list(MODES))
    ap.add_argument("--keep", type=Path, help="keep the projects (and caches) in this folder")
    args = ap.parse_args()
    sizes = args.sizes or ([25, 100, 400] if args.quick else [200, 800, 3200])
    base = args.keep or Path(tempfile.mkdtemp(prefix="bench-scale-"))
    modes = [m for m in MODES if m in args.modes]
    results: dict[tuple[int, str], dict] = {}
    try:
        for n in sizes:
            folder = base / f"episodes-{n}"
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "pyproject.toml").touch()
            cfg = folder / "scale.yaml"
            cfg.write_text(CONFIG.format(episodes=n))
            for i, mode in enumerate(modes):
                extra = [a for a in MODES[mode] if i > 0 or a not in ("--force", "scans")]
                r = results[(n, mode)] = run_mode(cfg, extra)
                top = ", ".join(f"{w:.0f}" for w in r["workers_mb"][:4])
                sim = f"  (simulate {r['simulate']:.1f} s)" if r["simulate"] else ""
                print(f"{n:6d} episodes {r['scans']:8d} scans  {mode:7s} wall {r['wall']:7.1f} s  "
                      f"chain {r['chain']:7.2f} s  driver {r['driver_mb']:6.0f} MB  workers [{top}] MB{sim}",
                      flush=True)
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
              f"chain time per episode {per_b / per_a:5.2f}x (linear: 1)")
    if "dask2" in modes and "jobs2" in modes:
        for n in sizes:
            ratio = results[(n, "dask2")]["chain"] / results[(n, "jobs2")]["chain"]
            wall = results[(n, "dask2")]["wall"] / results[(n, "jobs2")]["wall"]
            print(f"  dask / --jobs 2 at {n} episodes: chain {ratio:5.2f}x (target <= 1.2), wall {wall:5.2f}x")


if __name__ == "__main__":
    main()
