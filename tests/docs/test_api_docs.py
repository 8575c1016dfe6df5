"""The README's notebook example runs, and docs/design.md lists exactly the engine's public names."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pipeline

ROOT = Path(__file__).resolve().parents[2]


def test_readme_notebook_example_runs(tmp_path, monkeypatch, capsys):
    block = re.search(r"<!-- notebook -->\s*```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S)
    assert block, "README has no notebook example"
    (tmp_path / "docs" / "tutorial").mkdir(parents=True)
    (tmp_path / "pyproject.toml").touch()
    for name in ("smooth_plugin.py", "smoothed.yaml"):
        shutil.copy(ROOT / "docs" / "tutorial" / name, tmp_path / "docs" / "tutorial" / name)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block.group(1), "README.md", "exec"), scope)
    run = scope["run"]
    assert run.ok and run.summary["overrides"] == {"smooth_d.window": 8}
    assert run.pipeline.stages["smooth_d"].params.window == 8
    assert scope["logs"] and all(p.suffix == ".mcap" and p.is_file() for p in scope["logs"])
    assert "d_smooth" in scope["smoothed"].columns
    assert "{'smooth_d.window': 8}" in capsys.readouterr().out


def test_design_md_lists_the_public_api():
    text = (ROOT / "docs" / "design.md").read_text()
    paragraph = text[text.index("## Two layers, one contract"):text.index("## ", text.index("one contract"))]
    listed = set(re.findall(r"`(\w+)`", paragraph)) - {"pipeline", "__all__"}
    assert listed - {"check_stage"} == set(pipeline.__all__)
    for name in pipeline.__all__:
        assert getattr(pipeline, name) is not None
