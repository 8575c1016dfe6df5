"""The header's report link never gives a 404 (issue 31, small ones): a page says why there is no report."""

from __future__ import annotations

from pipeline.ui.app import create_app
from tests.pipeline.ui.asgi import asgi_get
from tests.pipeline.ui.conftest import CONFIG as WITH_REPORT

NO_REPORT = """\
name: plain
stages:
  - {id: runs, uses: scitos.simulate, with: {episodes: 1}}
"""


def _app(tmp_path):
    (tmp_path / "pipe.toml").write_text("")
    (tmp_path / "configs").mkdir()
    (tmp_path / "configs" / "plain.yaml").write_text(NO_REPORT)
    (tmp_path / "configs" / "uitest.yaml").write_text(WITH_REPORT)
    return create_app(sorted((tmp_path / "configs").glob("*.yaml")))


def test_a_pipeline_without_a_report_stage_says_so(tmp_path):
    app = _app(tmp_path)
    code, html = asgi_get(app, "/p/plain")
    assert code == 200 and 'href="/p/plain/report"' in html  # the header links it on every page
    code, html = asgi_get(app, "/p/plain/report")
    assert code == 200, html
    assert "has no report stage" in html and "report.markdown" in html


def test_a_report_stage_that_has_not_run_says_so(tmp_path):
    code, html = asgi_get(_app(tmp_path), "/p/uitest/report")
    assert code == 200, html
    assert "has not run for the current config" in html and "&#39;report&#39;" in html


def test_an_unknown_pipeline_is_still_not_found(tmp_path):
    code, _ = asgi_get(_app(tmp_path), "/p/nosuch/report")
    assert code == 404
