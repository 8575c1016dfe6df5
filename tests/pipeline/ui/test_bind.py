"""`pipe ui --host/--port`: a bad port is a clear error, an exposed host a warning (issue 29 weak 14)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from pipeline import cli
from pipeline.ui import app as ui_app


@pytest.fixture
def served(monkeypatch, tmp_path):
    """`pipe ui` with serving replaced by a record of its arguments; a config to serve."""
    calls = []
    monkeypatch.setattr(ui_app, "serve", lambda configs, **kw: calls.append(kw))
    cfg = tmp_path / "p.yaml"
    cfg.write_text("name: p\nstages: []\n")
    return calls, cfg


@pytest.mark.parametrize("port", ["70000", "-1", "0", "65536"])
def test_a_port_outside_the_tcp_range_is_a_config_error(served, port):
    calls, cfg = served
    result = CliRunner().invoke(cli.app, ["ui", str(cfg), "--port", port])
    assert result.exit_code == 2, result.output
    assert "Invalid value for '--port'" in result.output  # typer's range check: names the option and the bound
    assert "Traceback" not in result.output and calls == []


@pytest.mark.parametrize(("host", "where"), [("0.0.0.0", "every network this machine is on"),
                                             ("::", "every network this machine is on"),
                                             ("192.168.1.20", "the network")])
def test_a_host_that_is_not_loopback_is_served_with_a_warning(served, host, where):
    calls, cfg = served
    result = CliRunner().invoke(cli.app, ["ui", str(cfg), "--host", host])
    assert result.exit_code == 0, result.output
    assert f"warning --host {host} exposes the view to {where}: anyone who can reach port 8765" in result.output
    assert calls == [{"host": host, "port": 8765, "echo": cli.out.print}]


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1", "[::1]", "127.0.0.2"])
def test_loopback_hosts_give_no_warning(served, host):
    calls, cfg = served
    result = CliRunner().invoke(cli.app, ["ui", str(cfg), "--host", host, "--port", "9000"])
    assert result.exit_code == 0 and "warning" not in result.output and calls[0]["port"] == 9000


def test_serve_itself_refuses_a_bad_port_or_host():
    with pytest.raises(ValueError, match="port must be a TCP port from 1 to 65535, got 70000"):
        ui_app.serve([], port=70000)
    with pytest.raises(ValueError, match="host must be an address to bind"):
        ui_app.check_bind(" ", 8765)
