"""Print a validated pipeline's graph (``pipe dag``): plain text or a Mermaid flowchart.

Both show the graph the runner runs: matrices expanded into their variants,
each edge labelled with the input it binds (and the output, when the upstream
stage has more than one: ``split.train``, never a bare ``split``).
"""

from __future__ import annotations

from pipeline.graph import Pipeline, Ref


def _edges(pipeline: Pipeline, sid: str) -> list[tuple[str, Ref]]:
    node = pipeline.stages[sid]
    found = []
    for name, bound in node.inputs.items():
        for ref in bound if isinstance(bound, list) else [bound]:
            found.append((name, ref))
    return found


def _named(pipeline: Pipeline, ref: Ref) -> bool:
    """Whether an edge names its output: always when the upstream stage has several (``split.train``)."""
    outputs = pipeline.stages[ref.stage].spec.outputs
    return len(outputs) > 1 or ref.output != outputs[0]


def _ref_text(pipeline: Pipeline, ref: Ref) -> str:
    return str(ref) if _named(pipeline, ref) else ref.stage


def dag_text(pipeline: Pipeline) -> str:
    """One line per stage in run order: ``id (type) <- input: upstream, ...``."""
    lines = [f"{pipeline.name}: {len(pipeline.order)} stages"]
    width = max((len(s) for s in pipeline.order), default=0)
    for sid in pipeline.order:
        node = pipeline.stages[sid]
        ins = _edges(pipeline, sid)
        grouped: dict[str, list[str]] = {}
        for name, ref in ins:
            grouped.setdefault(name, []).append(_ref_text(pipeline, ref))
        arrow = "  <- " + "; ".join(f"{n}: {', '.join(r)}" for n, r in grouped.items()) if grouped else ""
        lines.append(f"  {sid.ljust(width)}  ({node.type}){arrow}")
    return "\n".join(lines)


def _label(text: str) -> str:
    return text.replace('"', "#quot;")


def dag_mermaid(pipeline: Pipeline) -> str:
    """A Mermaid ``flowchart TD``; paste it into Markdown (GitHub renders it)."""
    ids = {sid: f"s{i}" for i, sid in enumerate(pipeline.order)}
    lines = ["flowchart TD"]
    for sid in pipeline.order:
        lines.append(f'  {ids[sid]}["{_label(sid)}<br/><small>{_label(pipeline.stages[sid].type)}</small>"]')
    for sid in pipeline.order:
        for name, ref in _edges(pipeline, sid):
            label = f"{ref.output} -> {name}" if _named(pipeline, ref) else name
            lines.append(f'  {ids[ref.stage]} -->|"{_label(label)}"| {ids[sid]}')
    return "\n".join(lines)
