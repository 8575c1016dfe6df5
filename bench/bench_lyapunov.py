"""Benchmark of stability.lyapunov: batched certificates against the reference path, in the same run.

1. Certification alone (the exact unicycle, x^T P x, K = 6.0 ... 20.0: the values the main job
   certifies): numpy interval branch and bound over all values at once, against python-flint
   ball arithmetic box by box (the reference path), and the box counts of both.
2. The four stability.lyapunov stages of the main job (configs/door_simplified.yaml, read from
   the config), each run through the stage function in a fresh process (imports outside the
   timings): this code; this code on the reference path (``Settings(reference=True)``: ball
   arithmetic box by box, one solve_ivp per simulation start, finite-difference search); and
   the code before the stability work of issue 24 (``git archive`` of the commit before main
   first merged 'stability-speed', or ``--baseline REV``), all in the same run. Wall time and
   the process's CPU time per stage, with the load average when measured (the machine is
   shared: CPU time is the steadier number). Ratios for lyapunov_exact, and the four stages' total.

Usage: /work/venv/bin/python bench/bench_lyapunov.py [--quick] [--baseline REV]
(--quick: the baselines for lyapunov_exact only; the figures are drawn in every run, they are
part of the stages. ``--baseline main`` measures a branch against main, four stages each, with
the totals' ratio.)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from plugins.stability.candidates import make_candidate
from plugins.stability.certify import certify_negative, compile_family
from plugins.stability.certify_batch import certify_many, compile_batch_family
from plugins.stability.grid import Box
from plugins.stability.plants import PAPER_CONTROLLER, closed_loop, plant_from_spec, symbol
from plugins.stability.vdot import derive


def certification() -> None:
    k = symbol("K")
    loop = closed_loop(plant_from_spec("unicycle"), PAPER_CONTROLLER)
    cand = make_candidate("linearised", loop)
    vdot = derive(loop, cand).vdot
    syms = (k, *cand.aux)
    values = [{k: x, **cand.values({k: x})} for x in np.arange(6.0, 20.01, 0.5)]
    print(f"certification: {_load()}")
    t0 = time.perf_counter()
    ref_fam = compile_family(vdot, cand.expr, syms)
    ref = [certify_negative(ref_fam.bind(v), Box().bounds) for v in values]
    t_ref = time.perf_counter() - t0
    t0 = time.perf_counter()
    fam = compile_batch_family(vdot, cand.expr, syms)
    new = certify_many([fam.bind(v) for v in values], Box().bounds)
    t_new = time.perf_counter() - t0
    same = [a.outcome for a in ref] == [b.outcome for b in new]
    print(f"certification, {len(values)} values of K (compile included): reference {t_ref:.2f} s "
          f"({sum(c.boxes for c in ref)} boxes), batched {t_new:.2f} s ({sum(c.boxes for c in new)} boxes); "
          f"speed-up {t_ref / t_new:.1f}x; same outcomes: {same}")


_STAGES = """
import json, sys, tempfile, time
from pathlib import Path
from unittest import mock
import yaml
from pipeline import SimpleContext
import plugins.stability.closed_loop, plugins.stability.plots  # imports outside the timings
from plugins.stability import analysis, stages
fn = getattr(stages, "stability_lyapunov", None) or stages.run_lyapunov
reference, only = sys.argv[1] == "1", sys.argv[3:]
with open("configs/door_simplified.yaml") as fh:
    setups = {s["id"]: s["with"] for s in yaml.safe_load(fh)["stages"] if s["uses"] == "stability.lyapunov"}
base, times = analysis.Settings, {}
def settings(*a, **k):
    return base(*a, **{**k, "reference": True}) if reference else base(*a, **k)
with tempfile.TemporaryDirectory() as tmp, mock.patch.object(analysis, "Settings", settings):
    for sid, with_ in setups.items():
        if only and sid not in only:
            continue
        params = stages.LyapunovParams(**with_)
        t0, c0 = time.perf_counter(), time.process_time()
        fn({}, params, SimpleContext(files_dir=Path(tmp)))
        times[sid] = (time.perf_counter() - t0, time.process_time() - c0)
print(json.dumps(times))
"""


def _run_stages(tree: Path, reference: bool, quick: bool, only: tuple[str, ...] = ()) -> dict[str, list[float]]:
    """The main job's Lyapunov stages run from the code in ``tree``, in a fresh process: [wall, CPU] seconds per stage."""
    out = subprocess.run([sys.executable, "-c", _STAGES, str(int(reference)), str(int(quick)), *only], cwd=tree,
                         env={**os.environ, "PYTHONPATH": str(tree), "PYTHONWARNINGS": "ignore"},
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.1f} / {five:.1f} / {fifteen:.1f} (1/5/15 min, 2 cores)"


def stages(quick: bool, baseline: str) -> None:
    root = Path(__file__).resolve().parents[1]
    print(f"stages, before: {_load()}")
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp)
        archive = subprocess.run(["git", "-C", str(root), "archive", baseline, "pipeline", "plugins", "configs"],
                                 capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(old)], input=archive, check=True)
        before = _run_stages(old, False, quick, ("lyapunov_exact",) if quick else ())
    now = _run_stages(root, False, quick)
    ref = _run_stages(root, True, quick, ("lyapunov_exact",))
    for sid, (t, c) in now.items():
        extra = (f"; before ({baseline}) {before[sid][0]:.2f} s wall, {before[sid][1]:.2f} s CPU, "
                 f"speed-up {before[sid][1] / c:.1f}x CPU") if sid in before else ""
        print(f"{sid}: {t:.2f} s wall, {c:.2f} s CPU{extra}")
    (t, c), (rt, rc), (bt, bc) = now["lyapunov_exact"], ref["lyapunov_exact"], before["lyapunov_exact"]
    print(f"lyapunov_exact: {t:.2f} s wall / {c:.2f} s CPU; reference path (same code otherwise) {rt:.2f} / {rc:.2f} s "
          f"({rc / c:.1f}x CPU, {rt / t:.1f}x wall); baseline ({baseline}) {bt:.2f} / {bc:.2f} s "
          f"({bc / c:.1f}x CPU, {bt / t:.1f}x wall; target 20x)")
    total, total_cpu = sum(x[0] for x in now.values()), sum(x[1] for x in now.values())
    before_line = ""
    if set(before) == set(now):  # not --quick: the baseline ran all four
        b_wall, b_cpu = sum(x[0] for x in before.values()), sum(x[1] for x in before.values())
        before_line = f"; before ({baseline}) {b_wall:.2f} s wall, {b_cpu:.2f} s CPU ({b_cpu / total_cpu:.2f}x CPU)"
    print(f"the four stages together: {total:.2f} s wall, {total_cpu:.2f} s CPU{before_line} "
          f"(target 2 s on the quiet machine)")
    print(f"stages, after: {_load()}")


def _default_baseline() -> str:
    """The commit before main first merged 'stability-speed' (the code issue 24 measured)."""
    merges = subprocess.run(["git", "log", "--first-parent", "--format=%H", "--grep=Merge branch 'stability-speed'", "main"],
                            capture_output=True, text=True, check=True).stdout.split()
    if not merges:
        return subprocess.run(["git", "merge-base", "HEAD", "main"], capture_output=True, text=True,
                              check=True).stdout.strip()[:12]
    return merges[-1][:12] + "^1"


def main(quick: bool, baseline: str) -> None:
    certification()
    stages(quick, baseline)


if __name__ == "__main__":
    args = sys.argv[1:]
    rev = args[args.index("--baseline") + 1] if "--baseline" in args else _default_baseline()
    main("--quick" in args, rev)
