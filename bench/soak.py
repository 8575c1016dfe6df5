"""A longer soak of the robustness suite: more fuzz examples and kill points, fresh random cases.

    /work/venv/bin/python bench/soak.py [--scale N] [--quick] [-k EXPR]

Runs ``tests/robustness`` with ``PIPE_SOAK=N`` (default 10): every hypothesis ``max_examples`` and
the number of kill points are multiplied by N, and hypothesis is no longer derandomized, so each
soak explores cases CI has not seen (CI runs scale 1, the same cases every time). ``--quick`` is
scale 2. It prints, per test file, the wall time against the scale-1 run measured in the same
invocation (the baseline), so the ratio shows what the extra cases cost. Exit status is pytest's.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = ("test_config_fuzz.py", "test_mcap_fuzz.py", "test_csv_degenerate.py",
         "test_identification_degenerate.py", "test_kill_points.py", "test_concurrent_runs.py")


def run(file: str, scale: int, extra: list[str]) -> tuple[int, float]:
    env = {**os.environ, "PIPE_SOAK": str(scale)}
    t0 = time.perf_counter()
    code = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            str(ROOT / "tests" / "robustness" / file), *extra], cwd=ROOT, env=env,
                           stdout=subprocess.DEVNULL if scale == 1 else None)
    return code, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=int, default=10, help="multiplier of fuzz examples and kill points")
    ap.add_argument("--quick", action="store_true", help="scale 2")
    ap.add_argument("-k", default=None, help="pytest -k expression")
    args = ap.parse_args()
    scale = 2 if args.quick else max(1, args.scale)
    extra = ["-k", args.k] if args.k else []
    worst = 0
    rows = []
    for file in FILES:
        base_code, base_s = run(file, 1, extra)
        code, soak_s = run(file, scale, extra)
        worst = max(worst, base_code if base_code != 5 else 0, code if code != 5 else 0)
        rows.append((file, base_s, soak_s))
    print(f"\nsoak at scale {scale} (examples and kill points x{scale}), baseline scale 1 in the same run")
    print(f"{'file':40s} {'scale 1 s':>10s} {'soak s':>10s} {'ratio':>7s}")
    for file, base_s, soak_s in rows:
        print(f"{file:40s} {base_s:10.1f} {soak_s:10.1f} {soak_s / base_s:7.1f}")
    return worst


if __name__ == "__main__":
    sys.exit(main())
