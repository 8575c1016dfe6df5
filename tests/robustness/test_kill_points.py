"""A real pipeline SIGKILLed at random points inside its stages, then rerun: byte-identical outputs.

Each kill point is (stage, delay): the killer waits until that stage's staging folder appears in
the cache's ``tmp/`` (the stage has started), sleeps the delay, and sends SIGKILL, so kills land
inside stage functions, in the process pool, while Parquet is written, and around the commit's
rename. Killed runs use ``--force`` so every stage runs again and any stage can be hit. After
every kill, every entry visible in ``objects/`` must be complete and byte-identical to the
uninterrupted run (no half-written entry is ever visible, hence never read); the final rerun must
give exactly the reference's outputs.
"""

from __future__ import annotations

import json
import random
import subprocess
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.robustness.conftest import RUN_TIMEOUT_S, STAGES
from tests.robustness.helpers import SCALE, has_stages, kill_group, output_digests, pipe_run

pytestmark = [pytest.mark.slow, pytest.mark.skipif(
    not has_stages("scitos.simulate", "ingest.mcap", "door.features", "narmax.regressors", "narmax.ope"),
    reason="the built-in stages of the pipeline are not all registered yet",
)]

KILL_POINTS = len(STAGES) * SCALE  # every stage once at scale 1, then random ones
COUNT = {"kill_points": 0, "killed": 0}


def kill_at(cfg: Path, code: Path, key: str, delay: float) -> bool:
    """Run with --force, SIGKILL it ``delay`` s after the stage of ``key`` starts; False if it finished first."""
    tmp = cfg.parent / "datasets" / "cache" / "tmp"
    proc = pipe_run(cfg, "--force", jobs=2, code=code)
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while proc.poll() is None and time.monotonic() < deadline:
        if tmp.is_dir() and any(p.name.startswith(key + ".") for p in tmp.iterdir()):
            time.sleep(delay)
            break
        time.sleep(0.001)
    killed = proc.poll() is None
    kill_group(proc)  # the run and its process-pool workers, like a power cut
    proc.stdout.close()
    proc.stderr.close()
    return killed


def assert_visible_entries_complete(cache: Path, reference: dict[str, str]) -> None:
    objects = cache / "objects"
    if not objects.is_dir():
        return
    for entry in objects.glob("*/*"):
        manifest = json.loads((entry / "manifest.json").read_text())  # an entry exists iff its manifest does
        parts = manifest.get("parts", {})  # format 3: a partitioned output is its listed parts
        for name in manifest["outputs"]:
            for file in ([f"{name}.parts/{f}" for f in parts[name]["files"]] if name in parts
                         else [f"{name}.parquet"]):
                pq.read_metadata(entry / file)
    got = output_digests(cache)
    assert {k: reference[k] for k in got} == got, "a visible entry differs from the uninterrupted run"


def test_sigkill_at_random_points_then_rerun_is_byte_identical(reference, fresh_project):
    """The first kill hits a run on an empty cache; later ones hit --force reruns over committed entries."""
    cfg = fresh_project
    cache = cfg.parent / "datasets" / "cache"
    rng = random.Random(8 if SCALE == 1 else None)
    targets = rng.sample(STAGES, len(STAGES)) + [rng.choice(STAGES) for _ in range(KILL_POINTS - len(STAGES))]
    for stage in targets:
        COUNT["kill_points"] += 1
        COUNT["killed"] += kill_at(cfg, reference["code"], reference["keys"][stage], rng.uniform(0.0, 0.15))
        assert_visible_entries_complete(cache, reference["digests"])
    assert COUNT["killed"] >= KILL_POINTS // 2, COUNT
    rerun = pipe_run(cfg, "--json", jobs=2, code=reference["code"])
    out, err = rerun.communicate(timeout=RUN_TIMEOUT_S)
    assert rerun.returncode == 0, err.decode()
    assert output_digests(cache) == reference["digests"]
    statuses = {s["id"]: s["status"] for s in json.loads(out)["stages"]}
    assert set(statuses.values()) <= {"hit", "run"}


def test_a_rerun_after_sigkill_of_the_main_process_only_does_not_block(reference, fresh_project):
    """kill -9 of the main process alone (the OOM killer) leaves its pool workers alive.

    With a fork pool created inside a stage, the workers inherited that stage's key flock and the
    rerun blocked forever (seen with this test before cdef90c moved the pool to a forkserver).
    """
    cfg, code = fresh_project, reference["code"]
    tmp = cfg.parent / "datasets" / "cache" / "tmp"
    key = reference["keys"]["runs"]  # the first stage to use the process pool
    proc = pipe_run(cfg, jobs=2, code=code)
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while proc.poll() is None and time.monotonic() < deadline:
        if tmp.is_dir() and any(p.name.startswith(key + ".") for p in tmp.iterdir()):
            break
        time.sleep(0.001)
    time.sleep(0.05)
    COUNT["kill_points"] += 1
    proc.kill()  # the main process only: its pool workers live on
    proc.wait(RUN_TIMEOUT_S)
    rerun = pipe_run(cfg, jobs=2, code=code)
    try:
        rerun.communicate(timeout=30)
        finished = True
    except subprocess.TimeoutExpired:
        finished = False
    finally:
        kill_group(rerun)
        kill_group(proc)  # the orphaned workers are still in the killed run's process group
    assert finished, "the rerun blocked (on the key lock the killed run's orphaned workers hold)"
    assert output_digests(cfg.parent / "datasets" / "cache") == reference["digests"]
