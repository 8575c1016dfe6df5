"""Shared pieces of the robustness suite: the soak scale, a built-in plugin manager, projects, digests.

``PIPE_SOAK`` (an integer, default 1) multiplies every fuzz example count and
kill-point count; ``bench/soak.py`` sets it, so the soak is this suite with
more cases, not a second copy of it. At scale 1 hypothesis is derandomized so
that CI runs the same cases every time; a soak explores new ones.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

from hypothesis import HealthCheck, settings

from pipeline.plugins import DEFAULT_PLUGINS, PluginLoadError, PluginManager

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


def pipe_run(cfg: Path, *args: str, jobs: int = 1) -> subprocess.Popen:
    """``python -m pipeline run CFG`` in the project folder, as a user runs it."""
    env = {k: v for k, v in os.environ.items() if k != "PIPE_NO_BUILTINS"}
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.Popen(
        [sys.executable, "-m", "pipeline", "run", str(cfg), "--jobs", str(jobs), *args],
        cwd=cfg.parent, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )


def output_digests(cache_dir: Path) -> dict[str, str]:
    """Relative path -> sha256 of every stored output (tables and files); manifests hold timings."""
    out = {}
    for path in sorted((cache_dir / "objects").rglob("*")):
        if path.is_file() and path.name != "manifest.json":
            out[str(path.relative_to(cache_dir))] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out
