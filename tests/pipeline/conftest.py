from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.plugins import PluginManager

TOY = Path(__file__).with_name("toy_plugin.py")


@pytest.fixture
def pm() -> PluginManager:
    """A fresh manager with only the engine and the toy plugin: no built-ins."""
    manager = PluginManager(load_defaults=False, load_entry_points=False)
    manager.register_module(str(TOY))
    return manager


@pytest.fixture
def write_config(tmp_path):
    """Write a pipeline YAML into tmp_path (its cache goes to tmp_path/cache)."""

    def write(text: str, name: str = "pipe.yaml") -> Path:
        path = tmp_path / name
        path.write_text(text)
        (tmp_path / "pyproject.toml").touch()  # make tmp_path the project root
        return path

    return write
