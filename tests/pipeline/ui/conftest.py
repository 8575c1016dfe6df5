"""A small real project (simulate -> ingest -> features -> OPE -> report), run twice, served by uvicorn."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from pipeline.config import load_pipeline
from pipeline.plugins import get_plugin_manager
from pipeline.runner import Runner

CONFIG = """\
name: uitest
description: the web view's test pipeline
stages:
  - id: runs
    uses: scitos.simulate
    with: {episodes: 3, seed: 1, plot: true}
  - id: logs
    uses: ingest.mcap
    inputs: [runs]
  - id: features
    uses: door.features
    inputs: [logs]
  - id: terms
    uses: narmax.regressors
    inputs: [features]
    with: {inputs: [d, alpha, beta], output: [v, omega], degree: 1}
  - id: model
    uses: narmax.ope
    inputs: [terms]
  - id: report
    uses: report.markdown
    inputs: {tables: [model, runs.plot]}
    with: {title: UI test report, sections: [{title: Models, equations: [model], figures: [runs.plot]}]}
"""


@pytest.fixture(scope="session")
def project(tmp_path_factory) -> Path:
    """A project folder whose pipeline has run twice (the second run a full cache hit)."""
    root = tmp_path_factory.mktemp("uiproject")
    (root / "pipe.toml").write_text("")
    (root / "configs").mkdir()
    cfg = root / "configs" / "uitest.yaml"
    cfg.write_text(CONFIG)
    pm = get_plugin_manager()
    for _ in range(2):
        Runner(load_pipeline(cfg, pm), pm).run()
    return root


@pytest.fixture(scope="session")
def server(project):
    """The view of the project's configs on a free loopback port; yields its base URL."""
    import uvicorn

    from pipeline.ui.app import create_app

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    app = create_app(sorted((project / "configs").glob("*.yaml")))
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not srv.started:
        if time.monotonic() > deadline:
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    srv.should_exit = True
    thread.join(timeout=10)
