"""The web view under hostile or unlucky conditions (issue 26 item 10 and its web weak spots).

Each test works on its own copy of the project (damaging links, bytes or the history), served
in-process through the ASGI interface.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from pipeline.history import History
from pipeline.ui import views
from pipeline.ui.app import create_app
from tests.pipeline.ui.asgi import asgi_get, asgi_get_all


@pytest.fixture
def copy(project, tmp_path) -> Path:
    target = tmp_path / "project"
    shutil.copytree(project, target, symlinks=True)
    return target


def _app(root: Path):
    return create_app(sorted((root / "configs").glob("*.yaml")))


def _entry(root: Path, app, stage: str) -> Path:
    code, html = asgi_get(app, f"/p/uitest/stage/{stage}")
    assert code == 200, html
    key = re.search(r"cache key <code>([0-9a-f]{32})</code>", html).group(1)
    return root / "datasets" / "cache" / "objects" / key[:2] / key


def _flip(path: Path, at: int = 200) -> None:
    data = bytearray(path.read_bytes())
    data[at % len(data)] ^= 0xFF
    path.write_bytes(bytes(data))


def test_a_symlinked_files_folder_is_not_served(copy):
    app = _app(copy)
    entry = _entry(copy, app, "runs")
    shutil.rmtree(entry / "files")
    (entry / "files").symlink_to("/etc")
    code, body = asgi_get(app, f"/files/{entry.name}/passwd")
    assert code == 404 and "root:" not in body
    code, html = asgi_get(app, "/p/uitest/stage/runs")  # the stage page lists no figure from there
    assert f"/files/{entry.name}/" not in html


def test_a_symlinked_entry_folder_is_not_served(copy, tmp_path):
    app = _app(copy)
    entry = _entry(copy, app, "runs")
    outside = tmp_path / "outside"
    shutil.move(entry, outside)  # the same entry, now outside the cache, reached through a link
    (outside / "files" / "secret.txt").write_text("not the cache's")
    entry.symlink_to(outside)
    code, body = asgi_get(app, f"/files/{entry.name}/secret.txt")
    assert code == 404 and "not the cache's" not in body


def test_a_damaged_entry_shows_as_damaged_on_its_stage_page(copy):
    app = _app(copy)
    entry = _entry(copy, app, "model")
    _flip(next(entry.glob("*.parquet")))
    code, html = asgi_get(app, "/p/uitest/stage/model")
    assert code == 200 and "damaged: " in html and "(stage model, narmax.ope) is damaged" in html
    assert "content hash differs" in html
    assert "v(n) = 0.100" not in html  # nothing of the damaged entry is shown


def test_a_report_and_its_figures_are_served_only_when_they_verify(copy):
    app = _app(copy)
    code, html = asgi_get(app, "/p/uitest/report")
    assert code == 200
    base = re.search(r'<base href="/files/([0-9a-f]{32})/">', html).group(1)
    img = re.search(r'<img src="([^"]+\.png)"', html).group(1)
    entry = copy / "datasets" / "cache" / "objects" / base[:2] / base
    _flip(entry / "files" / img)
    code, html = asgi_get(app, f"/files/{base}/{img}")
    assert code == 409 and "damaged" in html
    code, html = asgi_get(app, "/p/uitest/report")
    assert code == 409 and "content hash differs" in html and "<h1>UI test report</h1>" not in html


def test_a_damaged_history_gives_pages_with_a_message(copy):
    app = _app(copy)
    run_id = History(copy / "datasets" / "cache").runs("uitest")[0].id
    for name in ("history.sqlite", "history.sqlite-wal", "history.sqlite-shm"):
        (copy / "datasets" / "cache" / name).unlink(missing_ok=True)
    (copy / "datasets" / "cache" / "history.sqlite").write_bytes(b"\xc1" * 8192)
    for page in ("/p/uitest", "/p/uitest/runs"):
        code, html = asgi_get(app, page)
        assert code == 200 and "is damaged" in html and "next &#39;pipe run&#39; moves it aside" in html
    code, html = asgi_get(app, f"/runs/{run_id}")
    assert code == 503 and "is damaged" in html


@pytest.mark.parametrize("path", ["/p/uitest/stage/%00", "/p/%00", "/runs/%00", "/files/{key}/a%00b.png",
                                  "/p/uitest/compare?run=%00"])
def test_a_nul_in_a_path_is_not_found(copy, path):
    app = _app(copy)
    entry = _entry(copy, app, "runs")
    code, body = asgi_get(app, path.replace("{key}", entry.name))
    assert code == 404 and "NUL" in body


def test_a_huge_run_id_is_a_bad_request(copy):
    app = _app(copy)
    assert asgi_get(app, "/runs/" + "2" * 100_000)[0] == 400
    assert asgi_get(app, "/p/uitest/compare?run=" + "2" * 100_000)[0] == 400
    assert asgi_get(app, "/runs/" + "2" * 900)[0] == 404  # under the bound: simply no such run


def test_sql_wildcards_match_only_themselves(copy):
    app = _app(copy)
    history = History(copy / "datasets" / "cache")
    (newest, _older) = history.runs("uitest")
    for wildcard in ("%25", "_", "2026%25", newest.id[:-1] + "_"):
        assert asgi_get(app, f"/runs/{wildcard}")[0] == 404, wildcard
    assert asgi_get(app, f"/runs/{newest.id[:-1]}")[0] == 200  # a real prefix still works


def test_the_compare_page_is_bounded(copy):
    app = _app(copy)
    ids = "&".join(f"run=20261218-0000{i:02d}" for i in range(views.MAX_COMPARE + 1))
    code, html = asgi_get(app, f"/p/uitest/compare?{ids}")
    assert code == 400 and f"at most {views.MAX_COMPARE} runs" in html


def test_requests_are_served_concurrently(copy, monkeypatch):
    """Two requests that each wait for the other: served one at a time, the first would wait in vain."""
    app = _app(copy)
    barrier = threading.Barrier(2, timeout=30)
    real = views.runs_view

    def meeting(ws, name):
        barrier.wait()  # BrokenBarrierError (a failed request) unless both are in a view at once
        return real(ws, name)

    monkeypatch.setattr(views, "runs_view", meeting)
    results = asgi_get_all(app, ["/p/uitest/runs", "/p/uitest/runs"])
    assert [code for code, _ in results] == [200, 200]
    assert not barrier.broken
    json.dumps(results)  # plain data


@pytest.mark.slow
def test_concurrent_page_loads_all_answer(copy):
    """48 pages planned at once in the threadpool (issue 29 weak 13: the code-hash memo was one
    module global, and overlapping plans ended each other's: 1 to 4 of 240 requests failed)."""
    app = _app(copy)
    pages = ["/p/uitest", "/p/uitest/runs", "/p/uitest/stage/model", "/p/uitest/stage/terms"] * 12
    codes = [code for code, _ in asgi_get_all(app, pages)]
    assert codes == [200] * len(pages)


@pytest.mark.slow
def test_the_first_answer_imports_no_plugin_and_validates_nothing(copy):
    """`pipe ui` answers at once: the index reads YAML only; the plugins are imported on first need."""
    code = (
        "import sys; from pathlib import Path; from pipeline.ui.app import create_app; "
        "from tests.pipeline.ui.asgi import asgi_get; "
        f"app = create_app(sorted(Path({str(copy / 'configs')!r}).glob('*.yaml'))); "
        "status, html = asgi_get(app, '/'); "
        "print(status, sorted(m for m in sys.modules if m.startswith('plugins.')))"
    )
    root = Path(__file__).parents[3]
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                          env={**os.environ, "PYTHONPATH": str(root)})
    assert done.stdout.strip() == "302 []", done.stderr  # one pipeline: redirected to its page, no plugin loaded
    app = _app(copy)
    assert asgi_get(app, "/p/uitest")[0] == 200  # the pipeline page then loads them


def test_concurrent_requests_take_turns_loading_configs(copy, monkeypatch):
    """Loading registers a config's `plugins:` in the shared manager (check, then register): never twice at once."""
    app = _app(copy)
    real = views.load_pipeline
    state = {"inside": 0, "most": 0}
    guard = threading.Lock()

    def counting(path, pm):
        with guard:
            state["inside"] += 1
            state["most"] = max(state["most"], state["inside"])
        try:
            threading.Event().wait(0.05)  # widen the window in which a second load would overlap
            return real(path, pm)
        finally:
            with guard:
                state["inside"] -= 1

    monkeypatch.setattr(views, "load_pipeline", counting)
    config = copy / "configs" / "uitest.yaml"
    config.write_text(config.read_text() + "plugins: []\n")
    results = asgi_get_all(app, ["/p/uitest/runs"] * 6)
    assert [code for code, _ in results] == [200] * 6 and state["most"] == 1


def test_pages_show_paths_relative_to_the_working_folder_or_home(tmp_path, monkeypatch):
    """Issue 22: a shared screenshot showed a developer's own folder path."""
    from pathlib import Path

    from pipeline.ui.app import shown_path

    assert shown_path(tmp_path / "configs" / "a.yaml", base=tmp_path) == "configs/a.yaml"
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert shown_path(tmp_path / "home" / "x" / "a.yaml", base=tmp_path / "elsewhere") == str(Path("~/x/a.yaml"))
    assert shown_path("/opt/data/a.yaml", base=tmp_path) == "/opt/data/a.yaml"
