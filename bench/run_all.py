"""Run every benchmark in this folder, one after the other, and keep their output.

Each benchmark prints its own ratios against a baseline measured in the same
run; this script only gathers them (machines are shared and noisy, so
compare ratios, not seconds).

    python bench/run_all.py [--quick] [--out bench-results.txt]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BENCHES = ["bench_simulator", "bench_ingest", "bench_ope", "bench_free_run", "bench_lyapunov", "bench_pipeline",
           "bench_cache", "bench_defaults", "bench_lasers", "bench_scale", "bench_fused"]
QUICK = {"bench_simulator", "bench_ingest", "bench_ope", "bench_free_run", "bench_lyapunov", "bench_lasers",
         "bench_scale", "bench_fused"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="smaller sizes where a benchmark offers them")
    ap.add_argument("--out", type=Path, help="also write everything to this file")
    args = ap.parse_args()
    chunks = []
    for name in BENCHES:
        cmd = [sys.executable, str(HERE / f"{name}.py")]
        if args.quick and name in QUICK:
            cmd.append("--quick")
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=HERE.parent, capture_output=True, text=True)
        head = f"=== {name} ({time.perf_counter() - t0:.1f} s, exit {proc.returncode})"
        text = "\n".join([head, proc.stdout.rstrip(), proc.stderr.rstrip() if proc.returncode else ""]).rstrip()
        print(text, flush=True)
        chunks.append(text)
    if args.out:
        args.out.write_text("\n\n".join(chunks) + "\n")


if __name__ == "__main__":
    main()
