"""The main job end to end: cold (empty cache) and warm (every stage a cache hit).

Prints wall times, the share of the warm rerun spent verifying content
hashes (each hit checks its entry), and, as a same-run baseline, the cost of starting the CLI
and importing every built-in plugin (``pipe stages``), which bounds what a
warm rerun can cost. Targets on a 2-core machine: cold < 60 s, warm < 3 s.

    python bench/bench_pipeline.py [--config configs/door_simplified.yaml] [--jobs 2] [--against main]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(cmd: list[str], cwd: Path = ROOT) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
    return time.perf_counter() - t0


def timed_verify(cache: Path) -> float:
    """Seconds to check every entry of ``cache`` against its manifest, as each cache hit does."""
    sys.path.insert(0, str(ROOT))
    from pipeline.cache import Cache

    store = Cache(cache)
    t0 = time.perf_counter()
    damaged = [k for k in store.entry_keys() if store.verify(k)]
    if damaged:
        sys.exit(f"damaged entries after a clean run: {damaged}")
    return time.perf_counter() - t0


def export(ref: str) -> Path:
    """The tree of git ``ref`` in a temporary folder (``git archive``: no checkout, no git state)."""
    tree = Path(tempfile.mkdtemp(prefix="bench-ref-"))
    archive = subprocess.run(["git", "archive", ref], cwd=ROOT, capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
    return tree


def against(ref: str, config: str, cache: Path, repeat: int, cold: float) -> None:
    """Warm reruns of this tree and of ``ref``'s, alternated so that both see the same machine load.

    ``ref``'s cold run follows this tree's (``cold`` seconds) and is printed beside it; cold runs
    are minutes apart, so their ratio is noisier than that of the alternated warm reruns.
    """
    tree = export(ref)
    other = Path(tempfile.mkdtemp(prefix="bench-cache-ref-"))
    pipe = [sys.executable, "-m", "pipeline", "run", config]
    try:
        ref_cold = timed([*pipe, "--cache", str(other)], cwd=tree)
        ours, theirs = [], []
        for _ in range(repeat):
            ours.append(timed([*pipe, "--cache", str(cache)]))
            theirs.append(timed([*pipe, "--cache", str(other)], cwd=tree))
    finally:
        shutil.rmtree(tree, ignore_errors=True)
        shutil.rmtree(other, ignore_errors=True)
    mine, base = sorted(ours)[repeat // 2], sorted(theirs)[repeat // 2]
    print(f"cold run, this tree vs {ref}: {cold:6.2f} s vs {ref_cold:6.2f} s   {cold / ref_cold:.2f}x")
    print(f"warm rerun, this tree vs {ref} (alternated, medians of {repeat}): {mine:6.2f} s vs {base:6.2f} s   "
          f"{mine / base:.2f}x")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--config", default="configs/door_simplified.yaml")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3, help="warm reruns (the median is printed)")
    ap.add_argument("--against", metavar="REF", help="also time warm reruns of git REF's tree (e.g. main)")
    args = ap.parse_args()
    cache = Path(tempfile.mkdtemp(prefix="bench-cache-"))
    pipe = [sys.executable, "-m", "pipeline"]
    try:
        startup = min(timed([*pipe, "stages", "--json"]) for _ in range(3))
        cold = timed([*pipe, "run", args.config, "--cache", str(cache), "--jobs", str(args.jobs)])
        warm = sorted(timed([*pipe, "run", args.config, "--cache", str(cache)]) for _ in range(args.repeat))
        warm_median = warm[len(warm) // 2]
        verify = min(timed_verify(cache) for _ in range(3))
        if args.against:
            against(args.against, args.config, cache, args.repeat, cold)
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    print(f"config: {args.config}  jobs: {args.jobs}")
    print(f"baseline (CLI start + import of every plugin): {startup:6.2f} s")
    print(f"cold run (empty cache):                        {cold:6.2f} s   target < 60 s   "
          f"{cold / startup:5.1f}x baseline")
    print(f"warm rerun (all cache hits, median of {args.repeat}):     {warm_median:6.2f} s   target < 3 s    "
          f"{warm_median / startup:5.1f}x baseline")
    print(f"warm / cold: {warm_median / cold:.3f}")
    print(f"verifying every entry's content hashes (done by the warm rerun): {verify:6.3f} s   "
          f"{verify / warm_median:.1%} of the warm rerun (warm rerun without it: "
          f"{warm_median / (warm_median - verify):.2f}x faster)")


if __name__ == "__main__":
    main()
