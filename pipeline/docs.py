"""Describe stage types from their specs and parameter schemas (for ``pipe stages``)."""

from __future__ import annotations

from typing import Any

from pydantic_core import PydanticUndefined

from pipeline.stage import StageSpec


def _type_text(annotation: Any) -> str:
    text = getattr(annotation, "__name__", None) if isinstance(annotation, type) else None
    return text or str(annotation).replace("typing.", "")


def describe_stage(spec: StageSpec) -> dict[str, Any]:
    params = []
    for name, field in spec.params.model_fields.items():
        default = None if field.default is PydanticUndefined else field.default
        if field.default_factory is not None:
            default = field.default_factory()
        params.append({
            "name": name,
            "type": _type_text(field.annotation),
            "required": field.is_required(),
            "default": default,
            "description": field.description or "",
        })
    return {
        "name": spec.name,
        "plugin": spec.plugin,
        "version": spec.version,
        "doc": spec.summary,
        "inputs": [{"name": i.name, "optional": i.optional, "many": i.many, "doc": i.doc}
                   for i in spec.input_specs],
        "outputs": list(spec.outputs),
        "params": params,
    }
