"""Every route of the web view over real HTTP, including what it must refuse."""

from __future__ import annotations

import re
import urllib.error
import urllib.request

import pytest

from pipeline.history import History


def get(url: str, method: str = "GET", headers: dict | None = None) -> tuple[int, dict, str]:
    req = urllib.request.Request(url, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=20) as r:
            return r.status, dict(r.headers), r.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read().decode("utf-8", "replace")


def test_pipeline_page_draws_every_stage_with_its_cache_status(server):
    code, headers, html = get(f"{server}/")  # one pipeline: redirected to it
    assert code == 200 and "<svg" in html
    for sid in ("runs", "logs", "features", "terms", "model", "report"):
        assert f'data-stage="{sid}"' in html and f'href="/p/uitest/stage/{sid}"' in html
    assert html.count("· cached</text>") == 6  # every stage is a cache hit after the runs
    assert "script" not in html.lower()
    assert "default-src 'none'" in headers["content-security-policy"]


def test_stage_page_shows_params_outputs_metrics_and_the_model(server):
    code, _, html = get(f"{server}/p/uitest/stage/model")
    assert code == 200
    assert "Output model" in html and "coefficient" in html
    assert "v(n) = 0.100 + 0.025*d(n)" in html  # Table 2, printed by the narmax plugin's pipe_format_table
    assert "omega.n_terms" in html  # metrics
    code, _, html = get(f"{server}/p/uitest/stage/runs")
    fig = re.search(r'src="(/files/[0-9a-f]{32}/[^"]+\.png)"', html)
    assert fig, "the simulator's trajectory figure is shown"
    code, headers, body = get(server + fig.group(1))
    assert code == 200 and headers["content-type"] == "image/png"


def test_runs_compare_and_run_pages(server, project):
    runs = History(project / "datasets" / "cache").runs("uitest")
    assert len(runs) == 2 and all(r.status == "ok" for r in runs)
    code, _, html = get(f"{server}/p/uitest/runs")
    assert code == 200 and all(r.id in html for r in runs)
    code, _, html = get(f"{server}/p/uitest/compare?run={runs[0].id}&run={runs[1].id}&metric=model.v.n_terms")
    assert code == 200 and "<polyline" in html and "model.v.n_terms" in html
    code, _, html = get(f"{server}/runs/{runs[0].id}")
    assert code == 200 and "features" in html and "hit" in html  # the second run: all cache hits


def test_report_page_renders_markdown_with_its_figures(server):
    code, _, html = get(f"{server}/p/uitest/report")
    assert code == 200 and "<h1>UI test report</h1>" in html
    base = re.search(r'<base href="(/files/[0-9a-f]{32}/)">', html).group(1)
    img = re.search(r'<img src="([^"]+\.png)"', html).group(1)
    assert get(server + base + img)[0] == 200


@pytest.mark.parametrize(
    "path",
    [
        "/files/" + "0" * 32 + "/report.md",  # no such entry
        "/files/../../etc/passwd",
        "/files/" + "a" * 31 + "/x",  # not a key
        "/files/{key}/../manifest.json",  # outside the entry's files folder
        "/files/{key}/%2e%2e/manifest.json",
        "/files/{key}/..%2f..%2f..%2fetc%2fpasswd",
        "/p/nope",
        "/p/uitest/stage/nope",
        "/runs/nope",
        "/static/../app.py",
        "/etc/passwd",
    ],
)
def test_refused_paths(server, path):
    code, _, html = get(f"{server}/p/uitest/stage/runs")
    key = re.search(r"/files/([0-9a-f]{32})/", html).group(1)
    code, _, body = get(server + path.replace("{key}", key))
    assert code == 404
    assert "root:" not in body and '"stage_id"' not in body


def test_read_only_and_loopback_only(server):
    for method in ("POST", "PUT", "DELETE"):
        assert get(f"{server}/p/uitest", method=method)[0] == 405
    assert get(f"{server}/p/uitest", headers={"Host": "attacker.example"})[0] == 400  # DNS rebinding
