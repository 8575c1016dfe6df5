"""Shared pieces of the robustness suite: the soak scale, a built-in plugin manager, projects, digests.

``PIPE_SOAK`` (an integer, default 1) multiplies every fuzz example count and
kill-point count; ``bench/soak.py`` sets it, so the soak is this suite with
more cases, not a second copy of it. At scale 1 hypothesis is derandomized so
that CI runs the same cases every time; a soak explores new ones.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
from functools import cache
from pathlib import Path

from hypothesis import HealthCheck, settings

from pipeline.plugins import DEFAULT_PLUGINS, PluginLoadError, PluginManager

# simulate -> ingest -> door features -> regressors -> ope, small sizes. Only the plugins it uses are
# named (with PIPE_NO_BUILTINS), so that each `pipe` process starts in seconds.
REAL_PIPELINE = """name: robust
plugins: [plugins.scitos.plugin, plugins.ingest.plugin, plugins.laser.plugin, plugins.narmax.plugin]
stages:
  - {id: runs, uses: scitos.simulate, with: {episodes: 6, seed: 2, max_time: 12, plot: false}}
  - {id: scans, uses: ingest.mcap, inputs: {files: runs.logs}}
  - {id: feats, uses: door.features, inputs: [scans], with: {drop_ranges: true}}
  - {id: reg, uses: narmax.regressors, inputs: [feats],
     with: {inputs: [d, alpha, beta], output: [v, omega], degree: 2, input_lags: 1}}
  - {id: ope, uses: narmax.ope, inputs: [reg], with: {criterion: n_terms, n_terms: 4}}
"""

ROOT = Path(__file__).resolve().parents[2]
SCALE = max(1, int(os.environ.get("PIPE_SOAK", "1") or 1))


def fuzz_settings(examples: int) -> settings:
    """Hypothesis settings for ``examples`` cases at scale 1 (times ``PIPE_SOAK`` in a soak)."""
    return settings(
        max_examples=examples * SCALE,
        deadline=None,
        derandomize=SCALE == 1,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much],
    )


@cache
def builtin_pm() -> PluginManager:
    """A manager with every built-in plugin that imports (no entry points), as ``pipe`` builds it."""
    pm = PluginManager(load_defaults=False, load_entry_points=False)
    for name in DEFAULT_PLUGINS:
        try:
            pm.register_module(name)
        except PluginLoadError:  # a plugin still being written: its stages are simply absent
            continue
    return pm


def has_stages(*names: str) -> bool:
    return all(n in builtin_pm().stages for n in names)


def make_project(folder: Path, config_text: str, name: str = "pipe.yaml") -> Path:
    """A project folder (pyproject.toml marks its root) holding one pipeline file."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pyproject.toml").touch()
    cfg = folder / name
    cfg.write_text(config_text)
    return cfg


def snapshot_code(dest: Path) -> Path:
    """Copy ``pipeline/`` and ``plugins/`` to ``dest``: subprocess runs then use one fixed version of
    the code (the cache key hashes it), even while the working tree is being edited."""
    for package in ("pipeline", "plugins"):
        shutil.copytree(ROOT / package, dest / package, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def pipe_run(cfg: Path, *args: str, jobs: int = 1, code: Path = ROOT) -> subprocess.Popen:
    """``python -m pipeline run CFG`` in the project folder, as a user runs it (built-ins the config names).

    ``code`` is the folder holding the ``pipeline`` and ``plugins`` packages to run.
    """
    env = {**os.environ, "PYTHONPATH": str(code), "PIPE_NO_BUILTINS": "1"}  # the config names its plugins
    return subprocess.Popen(
        [sys.executable, "-m", "pipeline", "run", str(cfg), "--jobs", str(jobs), *args],
        cwd=cfg.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        start_new_session=True,  # its own process group: the run and its pool workers, killable at once
    )


def kill_group(proc: subprocess.Popen) -> None:
    """SIGKILL a run started by ``pipe_run`` and its pool workers (a power cut), and reap it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(60)


def output_digests(cache_dir: Path) -> dict[str, str]:
    """Relative path -> sha256 of every stored output (tables and files); manifests hold timings."""
    out = {}
    for path in sorted((cache_dir / "objects").rglob("*")):
        if path.is_file() and path.name != "manifest.json":
            out[str(path.relative_to(cache_dir))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out
