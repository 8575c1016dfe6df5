"""The web view's HTTP side: Starlette routes over :mod:`pipeline.ui.views`, Jinja2 templates, uvicorn.

Read-only by construction: every route is a GET, no route runs a stage or
writes a file, and files are served only from cache entries' ``files``
folders (paths are resolved and must stay inside; anything else is 404).
It binds 127.0.0.1 unless told otherwise, answers only to loopback host
names (a DNS-rebinding guard), and sends a strict Content-Security-Policy:
the pages use no JavaScript at all, the DAG and plots are server-side SVG.
"""

from __future__ import annotations

import ipaddress
import threading
import time
from collections.abc import AsyncIterator, Callable, Sequence
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any
from urllib.parse import quote

from jinja2 import Environment, PackageLoader, select_autoescape
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from pipeline.history import HistoryError
from pipeline.ui import views
from pipeline.ui.views import BadRequest, Damaged, NotFound, Workspace

LOOPBACK = ["127.0.0.1", "localhost", "::1", "[::1]"]
MAX_PARAM = 1024  # characters of one path or query parameter: names, ids and file paths are far shorter
HEADERS = {
    "Content-Security-Policy": "default-src 'none'; img-src 'self'; style-src 'self'; base-uri 'self'; "
                               "form-action 'self'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}

_env = Environment(loader=PackageLoader("pipeline.ui", "templates"), autoescape=select_autoescape(["html"]))
_env.filters["when"] = lambda t: time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(t)) if t else "-"


def shown_path(path: str | Path, base: Path | None = None) -> str:
    """A path as the page shows it: relative to the folder ``pipe ui`` runs in when inside it, else with
    the home folder as ``~`` (a shared screenshot or page says no more of the machine than it must)."""
    p = Path(path)
    base = Path.cwd() if base is None else base
    try:
        return str(p.relative_to(base)) or "."
    except ValueError:
        pass
    try:
        return str(Path("~") / p.relative_to(Path.home()))
    except ValueError:
        return str(p)


_env.filters["shown"] = shown_path


def find_configs(root: Path) -> list[Path]:
    """The pipeline configs of a project: ``configs/**/*.yaml``."""
    folder = Path(root) / "configs"
    return sorted(folder.rglob("*.yaml")) if folder.is_dir() else []


def _page(template: str, code: int = 200, **context: Any) -> HTMLResponse:
    return HTMLResponse(_env.get_template(template).render(**context), status_code=code, headers=HEADERS)


def guard(view: Callable[[Request], Response]) -> Callable[[Request], Any]:
    """The view in a worker thread (requests are served concurrently), its refusals as error pages."""

    async def endpoint(request: Request) -> Response:
        values = [*request.path_params.values(), *request.query_params.values()]
        if any("\x00" in str(v) for v in values):
            return _page("error.html", 404, title="not found", message="no such page (a NUL character)")
        if any(len(str(v)) > MAX_PARAM for v in values):
            return _page("error.html", 400, title="bad request",
                         message=f"a parameter is longer than {MAX_PARAM} characters")
        try:
            return await run_in_threadpool(view, request)
        except NotFound as exc:
            return _page("error.html", 404, title="not found", message=str(exc))
        except BadRequest as exc:
            return _page("error.html", 400, title="bad request", message=str(exc))
        except Damaged as exc:
            return _page("error.html", 409, title="damaged cache entry", message=str(exc))
        except HistoryError as exc:
            return _page("error.html", 503, title="run history unavailable", message=str(exc))

    return endpoint


def create_app(configs: Sequence[Path], allowed_hosts: Sequence[str] | None = None, *,
               warm: bool = False) -> Starlette:
    """The app for these configs (tests call it directly; ``pipe ui`` serves it).

    ``warm`` imports the plugins in a thread once the server listens, so the first page that
    needs them (a pipeline's) finds them ready while the first answer (the index) waits for nothing.
    """
    ws = Workspace(list(configs))

    @asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        if warm:
            threading.Thread(target=lambda: ws.pm, name="load-plugins", daemon=True).start()
        yield


    def index(request: Request) -> Response:
        pipes = ws.pipelines()
        if len(pipes) == 1 and not pipes[0]["error"]:
            return RedirectResponse(f"/p/{quote(pipes[0]['name'], safe='')}", status_code=302)
        return _page("index.html", title="pipelines", pipelines=pipes)

    def pipeline_page(request: Request) -> Response:
        v = views.pipeline_view(ws, request.path_params["name"])
        return _page("pipeline.html", title=v["pipeline"].name, **v)

    def stage_page(request: Request) -> Response:
        v = views.stage_view(ws, request.path_params["name"], request.path_params["sid"])
        return _page("stage.html", title=f"{v['node'].id} · {v['pipeline'].name}", **v)

    def runs_page(request: Request) -> Response:
        v = views.runs_view(ws, request.path_params["name"])
        return _page("runs.html", title=f"runs · {v['pipeline'].name}", **v)

    def compare_page(request: Request) -> Response:
        ids = request.query_params.getlist("run")
        if len(ids) < 1:
            raise NotFound("choose at least one run to compare")
        v = views.compare_view(ws, request.path_params["name"], ids, request.query_params.get("metric"))
        return _page("compare.html", title=f"compare · {v['pipeline'].name}", **v)

    def run_page(request: Request) -> Response:
        v = views.run_view(ws, request.path_params["run_id"])
        return _page("run.html", title=f"run {v['run'].id}", **v)

    def report_page(request: Request) -> Response:
        v = views.report_view(ws, request.path_params["name"])
        return _page("report.html", title=f"report · {v['pipeline'].name}", **v)

    def file_page(request: Request) -> Response:
        path = views.resolve_file(ws, request.path_params["key"], request.path_params["path"])
        return FileResponse(path, headers=HEADERS)

    routes = [
        Route("/", guard(index)),
        Route("/p/{name}", guard(pipeline_page)),
        Route("/p/{name}/stage/{sid}", guard(stage_page)),
        Route("/p/{name}/runs", guard(runs_page)),
        Route("/p/{name}/compare", guard(compare_page)),
        Route("/p/{name}/report", guard(report_page)),
        Route("/runs/{run_id}", guard(run_page)),
        Route("/files/{key}/{path:path}", guard(file_page)),
        Mount("/static", StaticFiles(packages=[("pipeline.ui", "static")]), name="static"),
    ]
    hosts = list(allowed_hosts or LOOPBACK)
    return Starlette(routes=routes, lifespan=lifespan, middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=hosts)],
                     exception_handlers={404: _missing, 405: _read_only})


async def _missing(request: Request, exc: Exception) -> Response:
    return _page("error.html", 404, title="not found", message=f"no page {request.url.path}")


async def _read_only(request: Request, exc: Exception) -> Response:
    return _page("error.html", 405, title="read-only", message="this view is read-only: GET only")


def check_bind(host: str, port: int) -> str | None:
    """A ``ValueError`` for a port outside 1-65535 or an empty host (``pipe ui`` checks its options
    itself); a warning (else None) for a host that is not loopback, since the view has no login and
    shows everything the configs reach."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"port must be a TCP port from 1 to 65535, got {port!r}")
    if not isinstance(host, str) or not host.strip():
        raise ValueError(f"host must be an address to bind, such as 127.0.0.1, got {host!r}")
    try:
        loopback = ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        loopback = host.lower() == "localhost"
    if loopback:
        return None
    everywhere = host in ("0.0.0.0", "::", "[::]")
    return (f"--host {host} exposes the view to {'every network this machine is on' if everywhere else 'the network'}: "
            f"anyone who can reach port {port} may read the configs, cached tables, figures and run history it "
            "shows (it has no login); keep the default 127.0.0.1 unless that is what you want")


def serve(configs: Sequence[Path], *, host: str = "127.0.0.1", port: int = 8765,
          echo: Callable[[str], Any] = print) -> None:
    """Serve the view until interrupted (Ctrl-C)."""
    import uvicorn

    check_bind(host, port)
    hosts = LOOPBACK if host in LOOPBACK else [*LOOPBACK, host]
    app = create_app(configs, allowed_hosts=hosts, warm=True)
    echo(f"narmax-pipe view of {len(configs)} pipeline(s) on http://{host}:{port}/ (Ctrl-C stops it)")
    uvicorn.run(app, host=host, port=port, log_level="warning")
