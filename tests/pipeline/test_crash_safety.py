"""A run killed with SIGKILL at any moment, then rerun, gives the same bytes; concurrent runs agree."""

from __future__ import annotations

import hashlib
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.robustness.helpers import output_digests

pytestmark = pytest.mark.slow  # the fast subset: pytest -m "not slow"

TOY = Path(__file__).with_name("toy_plugin.py")



CONFIG = """name: crash
plugins: [toy_plugin.py]
stages:
  - {id: nums, uses: toy.numbers, with: {n: 12, sleep: 0.01}}
  - {id: files, uses: toy.files, with: {count: 30}}
  - {id: scaled, uses: toy.scale, inputs: [nums]}
  - {id: sum, uses: toy.total, inputs: [scaled, nums]}
"""


def make_project(root: Path) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "pyproject.toml").touch()
    shutil.copy(TOY, root / "toy_plugin.py")
    cfg = root / "crash.yaml"
    cfg.write_text(CONFIG)
    return cfg


def pipe(cfg: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PIPE_NO_BUILTINS": "1"}
    return subprocess.Popen([sys.executable, "-m", "pipeline", "run", str(cfg), *args], cwd=cfg.parent, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_sigkill_at_random_points_then_rerun_is_byte_identical(tmp_path):
    reference_cfg = make_project(tmp_path / "reference")
    assert pipe(reference_cfg).wait(60) == 0
    reference = output_digests(reference_cfg.parent / "datasets" / "cache")
    cfg = make_project(tmp_path / "killed")
    rng = random.Random(7)
    kills = 0
    for _ in range(6):
        proc = pipe(cfg, "--force")
        time.sleep(rng.uniform(0.05, 0.8))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait(60)
    assert kills >= 3
    rerun = pipe(cfg)
    out, err = rerun.communicate(timeout=60)
    assert rerun.returncode == 0, err.decode()
    assert output_digests(cfg.parent / "datasets" / "cache") == reference


def test_two_concurrent_runs_on_one_cache_agree(tmp_path):
    cfg = make_project(tmp_path / "shared")
    a, b = pipe(cfg, "--json"), pipe(cfg, "--json")
    assert a.wait(60) == 0 and b.wait(60) == 0, (a.stderr.read(), b.stderr.read())
    reference_cfg = make_project(tmp_path / "reference")
    assert pipe(reference_cfg).wait(60) == 0
    assert output_digests(cfg.parent / "datasets" / "cache") == output_digests(
        reference_cfg.parent / "datasets" / "cache")
    assert not [p for p in (cfg.parent / "datasets" / "cache" / "tmp").iterdir() if not p.name.startswith("trash")]


def test_digest_helper_sees_every_file(tmp_path):
    cfg = make_project(tmp_path / "p")
    assert pipe(cfg).wait(60) == 0
    digests = output_digests(cfg.parent / "datasets" / "cache")
    assert len([k for k in digests if k.endswith(".txt")]) == 30
    assert all(len(v) == hashlib.sha256().digest_size * 2 for v in digests.values())
