"""The output folder replaces only what narmax-pipe wrote there (issue 26, item 1).

A config's ``output:`` may name a user's folder, or the project itself (``output: .``); a stage
id may equal a folder that is there (``important``, ``docs``). The run must refuse, naming the
folder, and remove nothing; its own folders (marked, or named in an older run's summary) are
replaced as before.

Issue 29: a folder is the tool's only where the tool wrote it. A marker lists the files each stage
wrote and only those are replaced or removed; a folder without one is never touched, whatever
``summary.json`` says.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.config import load_pipeline
from pipeline.output_folder import MARKER, ForeignOutput
from pipeline.runner import Runner


def config(root: Path, output: str, stage: str = "important", count: int = 3) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "pyproject.toml").touch()
    cfg = root / "out.yaml"
    cfg.write_text(f"name: out\noutput: {output}\nstages:\n"
                   f"  - {{id: {stage}, uses: toy.files, with: {{count: {count}}}}}\n")
    return cfg


def run(pm, cfg: Path) -> dict:
    return Runner(load_pipeline(cfg, pm), pm).run()


def tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_users_folder_named_by_a_stage_is_never_replaced(pm, tmp_path):
    mine = tmp_path / "mine"
    (mine / "important" / "deep").mkdir(parents=True)
    (mine / "important" / "deep" / "thesis.tex").write_text("years of work")
    before = tree(mine)
    cfg = config(tmp_path / "p", str(mine))
    with pytest.raises(ForeignOutput, match=rf"output folder: {mine / 'important'} was not written by narmax-pipe"):
        run(pm, cfg)
    assert tree(mine) == before
    with pytest.raises(ForeignOutput):  # now cached: refused before anything runs
        run(pm, cfg)
    assert tree(mine) == before


def test_a_foreign_summary_json_is_not_overwritten(pm, invoke_cli, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.json").write_text('{"my": "results"}')
    cfg = config(tmp_path / "p", str(mine), stage="figures")
    result = invoke_cli("run", str(cfg))
    assert result.exit_code == 1 and f"{mine / 'summary.json'} was not written by narmax-pipe" in result.output
    assert "Traceback" not in result.output
    assert (mine / "summary.json").read_text() == '{"my": "results"}' and not (mine / "figures").exists()


def test_output_dot_with_a_stage_called_docs_keeps_the_projects_docs(pm, tmp_path):
    root = tmp_path / "p"
    (root / "docs").mkdir(parents=True)
    (root / "docs" / "design.md").write_text("# design")
    cfg = config(root, ".", stage="docs")
    with pytest.raises(ForeignOutput, match="docs was not written"):
        run(pm, cfg)
    assert (root / "docs" / "design.md").read_text() == "# design" and not (root / "summary.json").exists()


def test_its_own_folders_are_replaced_and_list_what_they_hold(pm, tmp_path):
    cfg = config(tmp_path / "p", "runs")
    out = tmp_path / "p" / "runs"
    run(pm, cfg)
    assert sorted(tree(out / "important")) == [MARKER, "part0.txt", "part1.txt", "part2.txt"]
    marker = json.loads((out / "important" / MARKER).read_text())
    assert list(marker["files"]) == ["part0.txt", "part1.txt", "part2.txt"] and marker["stage"] == "important"
    assert marker["files"]["part0.txt"] == (out / "important" / "part0.txt").stat().st_ino
    config(tmp_path / "p", "runs", count=1)
    run(pm, cfg)
    assert sorted(tree(out / "important")) == [MARKER, "part0.txt"]
    assert list(json.loads((out / "important" / MARKER).read_text())["files"]) == ["part0.txt"]
    assert json.loads((out / "summary.json").read_text())["ok"] is True
    assert sorted(p.name for p in out.iterdir()) == ["important", "summary.json"]  # no leftovers


def test_a_rerun_leaves_a_linked_folder_alone_and_relinks_one_that_changed(pm, tmp_path):
    cfg = config(tmp_path / "p", "runs")
    folder = tmp_path / "p" / "runs" / "important"
    run(pm, cfg)
    before = folder.stat().st_ino
    assert run(pm, cfg)["stages"][0]["status"] == "hit"
    assert folder.stat().st_ino == before  # not replaced: it held links to exactly the entry's files
    (folder / "part1.txt").unlink()
    (folder / "notes.txt").write_text("mine")
    run(pm, cfg)
    assert sorted(tree(folder)) == [MARKER, "notes.txt", "part0.txt", "part1.txt", "part2.txt"]
    (folder / "part2.txt").unlink()
    (folder / "part2.txt").write_text("file 2\n")  # a copy with the same bytes (a restored backup): still ours
    run(pm, cfg)
    entry = next((tmp_path / "p" / "datasets" / "cache" / "objects").glob("*/*/files"))
    assert (folder / "part2.txt").stat().st_ino == (entry / "part2.txt").stat().st_ino
    assert (folder / "notes.txt").read_text() == "mine"


def test_a_copied_project_keeps_running(pm, tmp_path):
    """A copy of the project (new inodes everywhere) and a damaged entry: the output copies are still the tool's."""
    cfg = config(tmp_path / "p", "runs")
    run(pm, cfg)
    shutil.copytree(tmp_path / "p", tmp_path / "q")
    entry = next((tmp_path / "q" / "datasets" / "cache" / "objects").glob("*/*/files"))
    (entry / "part1.txt").write_text("damaged")  # the entry is quarantined and rebuilt; the output copy is intact
    summary = run(pm, tmp_path / "q" / "out.yaml")
    assert summary["ok"] and "damaged" in summary["stages"][0]["warnings"][0]
    folder = tmp_path / "q" / "runs" / "important"
    rebuilt = next((tmp_path / "q" / "datasets" / "cache" / "objects").glob("*/*/files"))
    assert all((folder / n).stat().st_ino == (rebuilt / n).stat().st_ino for n in ("part0.txt", "part1.txt"))


def test_a_listed_file_the_user_saved_over_is_theirs(pm, tmp_path):
    """A figure saved over by an editor (a new file, other bytes) is neither replaced nor removed."""
    cfg = config(tmp_path / "p", "runs")
    folder = tmp_path / "p" / "runs" / "important"
    run(pm, cfg)
    (folder / "part1.txt").unlink()
    (folder / "part1.txt").write_text("my edit")
    with pytest.raises(ForeignOutput, match="holds part1.txt, which narmax-pipe did not write"):
        run(pm, cfg)
    config(tmp_path / "p", "runs", count=1)  # the stage no longer writes part1.txt: it stays, unlisted
    run(pm, cfg)
    assert sorted(tree(folder)) == [MARKER, "part0.txt", "part1.txt"] and (folder / "part1.txt").read_text() == "my edit"
    assert list(json.loads((folder / MARKER).read_text())["files"]) == ["part0.txt"]


# -- issue 29: the manifest of an output folder lists what each stage wrote ---------------------
def test_an_unmarked_folder_named_in_the_summary_is_still_not_ours(pm, invoke_cli, tmp_path):
    """Issue 29, broken 1: a stage that wrote no files is named in summary.json; its folder stays the user's."""
    root = tmp_path / "p"
    (root / "out" / "figures").mkdir(parents=True)
    (root / "out" / "figures" / "thesis.png").write_text("mine")
    cfg = config(root, "out", stage="figures", count=0)
    first = invoke_cli("run", str(cfg))
    assert first.exit_code == 0, first.output
    assert "figures" in {s["id"] for s in json.loads((root / "out" / "summary.json").read_text())["stages"]}
    second = invoke_cli("run", str(cfg), "--set", "figures.count=3")
    assert second.exit_code == 1 and "figures was not written by narmax-pipe" in second.output, second.output
    assert "thesis.png" in second.output and "Traceback" not in second.output
    assert tree(root / "out" / "figures") == {"thesis.png": b"mine"}
    assert invoke_cli("run", str(cfg), "--set", "figures.count=3").exit_code == 1  # cached now: still refused
    assert tree(root / "out" / "figures") == {"thesis.png": b"mine"}


def test_output_dot_keeps_the_projects_docs_after_a_run_that_named_the_stage(pm, invoke_cli, tmp_path):
    """Issue 29, broken 1 with ``output: .``: a stage ``docs`` that wrote nothing, then files."""
    root = tmp_path / "p"
    (root / "docs").mkdir(parents=True)
    (root / "docs" / "index.md").write_text("# the project")
    cfg = config(root, ".", stage="docs", count=0)
    assert invoke_cli("run", str(cfg)).exit_code == 0
    result = invoke_cli("run", str(cfg), "--set", "docs.count=2")
    assert result.exit_code == 1 and "docs was not written by narmax-pipe" in result.output, result.output
    assert tree(root / "docs") == {"index.md": b"# the project"}


def test_a_users_file_in_a_marked_folder_survives_a_cached_rerun(pm, invoke_cli, tmp_path):
    """Issue 29, weak 19: ``out/runs/NOTES.txt`` beside the stage's files, then a fully cached rerun."""
    cfg = config(tmp_path / "p", "out", stage="runs")
    folder = tmp_path / "p" / "out" / "runs"
    assert invoke_cli("run", str(cfg)).exit_code == 0
    (folder / "NOTES.txt").write_text("my notes")
    (folder / "mine").mkdir()
    (folder / "mine" / "plot.png").write_text("png")
    again = invoke_cli("run", str(cfg), "--json")
    assert again.exit_code == 0 and [s["status"] for s in json.loads(again.stdout)["stages"]] == ["hit"]
    assert (folder / "NOTES.txt").read_text() == "my notes" and (folder / "mine" / "plot.png").read_text() == "png"
    config(tmp_path / "p", "out", stage="runs", count=1)  # fewer files: only the tool's are removed
    assert invoke_cli("run", str(cfg)).exit_code == 0
    assert sorted(tree(folder)) == [MARKER, "NOTES.txt", "mine/plot.png", "part0.txt"]


def test_a_users_file_where_the_stage_writes_is_refused_naming_it(pm, invoke_cli, tmp_path):
    cfg = config(tmp_path / "p", "out", stage="runs", count=2)
    folder = tmp_path / "p" / "out" / "runs"
    assert invoke_cli("run", str(cfg)).exit_code == 0
    (folder / "part2.txt").write_text("mine, not the tool's")
    before = tree(folder)
    config(tmp_path / "p", "out", stage="runs", count=3)
    result = invoke_cli("run", str(cfg))
    assert result.exit_code == 1 and f"{folder} holds part2.txt, which narmax-pipe did not write" in result.output
    assert tree(folder) == before and "Traceback" not in result.output


def test_a_marker_of_the_first_format_owns_only_the_links_to_its_entry(pm, tmp_path):
    """Folders written by the last version (a marker without ``files``) are updated; the user's files stay."""
    cfg = config(tmp_path / "p", "out")
    folder = tmp_path / "p" / "out" / "important"
    run(pm, cfg)
    marker = json.loads((folder / MARKER).read_text())
    (folder / MARKER).write_text(json.dumps({"stage": "important", "key": marker["key"]}) + "\n")
    (folder / "thesis.tex").write_text("mine")
    config(tmp_path / "p", "out", count=1)
    run(pm, cfg)
    assert sorted(tree(folder)) == [MARKER, "part0.txt", "thesis.tex"]


def test_a_symlink_in_a_stage_folder_is_not_written_through(pm, tmp_path):
    cfg = config(tmp_path / "p", "out", count=2)
    folder = tmp_path / "p" / "out" / "important"
    run(pm, cfg)
    elsewhere = tmp_path / "elsewhere.txt"
    elsewhere.write_text("not yours")
    (folder / "part1.txt").unlink()
    (folder / "part1.txt").symlink_to(elsewhere)
    with pytest.raises(ForeignOutput, match="holds part1.txt"):
        run(pm, cfg)
    assert elsewhere.read_text() == "not yours" and (folder / "part1.txt").is_symlink()


def test_a_listed_file_is_never_removed_through_a_linked_folder(tmp_path):
    """A marker lists ``sub/x``; the user made ``sub`` a link to their own folder: nothing there is removed."""
    from pipeline import output_folder

    entry = tmp_path / "entry"
    (entry / "sub").mkdir(parents=True)
    (entry / "sub" / "x").write_text("tool")
    out = tmp_path / "out"
    output_folder.link_stage(out, "s", "k1", entry)
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "x").write_text("mine")
    shutil.rmtree(out / "s" / "sub")
    (out / "s" / "sub").symlink_to(theirs, target_is_directory=True)
    other = tmp_path / "other"
    (other / "y").parent.mkdir(parents=True)
    (other / "y").write_text("tool")
    output_folder.link_stage(out, "s", "k2", other)  # sub/x is no longer written: removed, but not through the link
    assert (theirs / "x").read_text() == "mine" and (out / "s" / "y").read_text() == "tool"


def test_output_at_the_cache_root_is_a_config_error(pm, invoke_cli, tmp_path):
    """Issue 29, weak 1: ``output:`` naming the cache (a stage ``tmp`` would be the cache's tmp/)."""
    for output in ("datasets/cache", "datasets/cache/objects"):
        cfg = config(tmp_path / "p", output, stage="tmp")
        result = invoke_cli("run", str(cfg))
        assert result.exit_code == 2 and "is inside the cache folder" in result.output, result.output
        assert "Traceback" not in result.output
    cache = tmp_path / "p" / "datasets" / "cache"
    assert not (cache / "tmp").exists() and not (cache / "summary.json").exists()


def test_output_naming_a_regular_file_is_a_clear_error(pm, invoke_cli, tmp_path):
    """Issue 29, weak 2: was a 47-line FileExistsError traceback."""
    root = tmp_path / "p"
    root.mkdir()
    (root / "results.txt").write_text("mine")
    cfg = config(root, "results.txt")
    result = invoke_cli("run", str(cfg))
    assert result.exit_code == 1 and "results.txt was not written by narmax-pipe (it is a file" in result.output
    assert "Traceback" not in result.output and (root / "results.txt").read_text() == "mine"


def test_an_output_folder_that_cannot_be_written_is_one_clear_error(pm, invoke_cli, tmp_path, monkeypatch):
    from pipeline import output_folder

    def full(src, dst):
        raise OSError(28, "No space left on device", str(dst))

    monkeypatch.setattr(output_folder, "_link", full)
    cfg = config(tmp_path / "p", "out")
    result = invoke_cli("run", str(cfg))
    assert result.exit_code == 1 and "output folder: cannot write" in result.output, result.output
    assert "No space left on device" in result.output and "the results are cached" in result.output
    assert "Traceback" not in result.output


@pytest.fixture
def invoke_cli(pm, monkeypatch):
    monkeypatch.setattr(cli, "get_plugin_manager", lambda: pm)
    runner = CliRunner()
    return lambda *args: runner.invoke(cli.app, list(args))
