"""Server-side SVG: the pipeline DAG (a layered drawing, each stage a link) and metric plots.

Drawn on the server so the page needs no JavaScript and no vendored library:
the DAG is small (tens of stages) and a layered layout with one barycentre
pass (Sugiyama's heuristic, first sweep) keeps edges short and mostly
uncrossed. Every text is escaped here; templates include the result as-is.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from html import escape

NODE_W, NODE_H, GAP_X, GAP_Y, PAD = 180, 46, 44, 18, 14
STATUS_FILL = {"hit": "#d9f2dd", "run": "#fff1c7", "failed": "#f8d7da"}
STATUS_LABEL = {"hit": "cached", "run": "will run", "failed": "failed"}


def layers(order: Sequence[str], upstream: Mapping[str, Sequence[str]]) -> dict[str, int]:
    """Each stage's column: the length of the longest path from a source (``order`` is topological)."""
    depth: dict[str, int] = {}
    for sid in order:
        depth[sid] = 1 + max((depth[u] for u in upstream.get(sid, ()) if u in depth), default=-1)
    return depth


def layout(order: Sequence[str], upstream: Mapping[str, Sequence[str]]) -> dict[str, tuple[float, float]]:
    """Top-left corner of every node: columns by layer, rows ordered by the mean row of their upstreams."""
    depth = layers(order, upstream)
    columns: dict[int, list[str]] = {}
    for sid in order:
        columns.setdefault(depth[sid], []).append(sid)
    row: dict[str, float] = {}
    for col in sorted(columns):
        ids = columns[col]
        if col > 0:
            first = {sid: i for i, sid in enumerate(ids)}

            def bary(sid: str, first: dict[str, int] = first) -> tuple[float, int]:
                ups = [row[u] for u in upstream.get(sid, ()) if u in row]
                return (sum(ups) / len(ups) if ups else float(first[sid]), first[sid])

            ids.sort(key=bary)
        for i, sid in enumerate(ids):
            row[sid] = float(i)
    return {sid: (PAD + depth[sid] * (NODE_W + GAP_X), PAD + row[sid] * (NODE_H + GAP_Y)) for sid in order}


def dag_svg(order: Sequence[str], upstream: Mapping[str, Sequence[str]], types: Mapping[str, str],
            status: Mapping[str, str], href: Mapping[str, str]) -> str:
    """The DAG as an inline SVG; each node links to ``href[stage]`` and is coloured by ``status``."""
    pos = layout(order, upstream)
    width = max((x for x, _ in pos.values()), default=0) + NODE_W + PAD
    height = max((y for _, y in pos.values()), default=0) + NODE_H + PAD
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" class="dag" width="{width:.0f}" height="{height:.0f}" '
             f'viewBox="0 0 {width:.0f} {height:.0f}" role="img" aria-label="pipeline graph">',
             '<defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" markerHeight="7" '
             'orient="auto"><path d="M0,0 L10,5 L0,10 z" fill="#777"/></marker></defs>']
    for sid in order:
        x2, y2 = pos[sid]
        for u in upstream.get(sid, ()):
            if u not in pos:
                continue
            x1, y1 = pos[u][0] + NODE_W, pos[u][1] + NODE_H / 2
            mid = (x1 + x2) / 2
            parts.append(f'<path class="edge" d="M{x1:.0f},{y1:.0f} C{mid:.0f},{y1:.0f} {mid:.0f},{y2 + NODE_H / 2:.0f} '
                         f'{x2:.0f},{y2 + NODE_H / 2:.0f}" fill="none" stroke="#999" marker-end="url(#arrow)"/>')
    for sid in order:
        x, y = pos[sid]
        st = status.get(sid, "")
        fill = STATUS_FILL.get(st, "#eef")
        label = STATUS_LABEL.get(st, st)
        parts.append(
            f'<a href="{escape(href[sid])}" class="node" data-stage="{escape(sid)}">'
            f"<title>{escape(sid)} ({escape(types.get(sid, ''))}): {escape(label)}</title>"
            f'<rect x="{x:.0f}" y="{y:.0f}" width="{NODE_W}" height="{NODE_H}" rx="7" fill="{fill}" stroke="#556"/>'
            f'<text x="{x + 10:.0f}" y="{y + 19:.0f}" class="sid">{escape(_fit(sid, 24))}</text>'
            f'<text x="{x + 10:.0f}" y="{y + 36:.0f}" class="stype">{escape(_fit(types.get(sid, ""), 22))}'
            f" · {escape(label)}</text></a>"
        )
    parts.append("</svg>")
    return "".join(parts)


def line_plot(labels: Sequence[str], series: Mapping[str, Sequence[float | None]], title: str) -> str:
    """A small line plot of one or more series over ``labels`` (runs), missing values skipped."""
    w, h, left, bottom, top, right = 640, 260, 60, 60, 28, 16
    values = [v for s in series.values() for v in s if v is not None]
    if not values or not labels:
        return '<p class="empty">no values to plot</p>'
    lo, hi = min(values), max(values)
    if hi == lo:
        lo, hi = lo - 1, hi + 1
    n = len(labels)
    sx = lambda i: left + (w - left - right) * (i / (n - 1) if n > 1 else 0.5)  # noqa: E731
    sy = lambda v: top + (h - top - bottom) * (1 - (v - lo) / (hi - lo))  # noqa: E731
    colours = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" class="plot" width="{w}" height="{h}" viewBox="0 0 {w} {h}">',
           f'<text x="{left}" y="18" class="ptitle">{escape(title)}</text>',
           f'<line x1="{left}" y1="{h - bottom}" x2="{w - right}" y2="{h - bottom}" stroke="#333"/>',
           f'<line x1="{left}" y1="{top}" x2="{left}" y2="{h - bottom}" stroke="#333"/>',
           f'<text x="{left - 6}" y="{sy(hi) + 4:.0f}" text-anchor="end" class="tick">{hi:.4g}</text>',
           f'<text x="{left - 6}" y="{sy(lo) + 4:.0f}" text-anchor="end" class="tick">{lo:.4g}</text>']
    for i, lab in enumerate(labels):
        out.append(f'<text x="{sx(i):.0f}" y="{h - bottom + 14}" text-anchor="end" class="tick" '
                   f'transform="rotate(-30 {sx(i):.0f} {h - bottom + 14})">{escape(_fit(lab, 18))}</text>')
    for k, (name, ys) in enumerate(series.items()):
        colour = colours[k % len(colours)]
        pts = [(sx(i), sy(v)) for i, v in enumerate(ys) if v is not None]
        out.append(f'<polyline fill="none" stroke="{colour}" stroke-width="2" points="'
                   + " ".join(f"{x:.1f},{y:.1f}" for x, y in pts) + '"/>')
        out += [f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3.5" fill="{colour}"/>' for x, y in pts]
        out.append(f'<text x="{w - right}" y="{18 + 14 * k}" text-anchor="end" fill="{colour}" class="tick">'
                   f"{escape(name)}</text>")
    out.append("</svg>")
    return "".join(out)


def _fit(text: str, n: int) -> str:
    return text if len(text) <= n else text[: n - 1] + "…"
