"""The validated pipeline as a graph: stages with bound inputs, in a run order.

``pipeline.config`` builds it from a YAML file (or a dict) and
``pipeline.matrix`` expands its sweeps; the runner, the CLI and the Python API
read it. It holds no YAML and runs nothing, so every engine module can import
it without a cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.plugins import PluginManager
from pipeline.stage import Params, StageSpec


@dataclass(frozen=True)
class Ref:
    """A reference to one output of an upstream stage: ``stage`` or ``stage.output``."""

    stage: str
    output: str
    gather: bool = False  # ``stage[*]``: every variant of a swept stage (see pipeline.matrix)

    def __str__(self) -> str:
        return f"{self.stage}.{self.output}"


@dataclass
class StageNode:
    id: str
    type: str
    spec: StageSpec
    params: Params
    inputs: dict[str, Ref | list[Ref]]
    line: int | None = None
    column: int | None = None
    description: str = ""
    variant: dict[str, Any] = field(default_factory=dict)  # swept parameter -> value (pipeline.matrix)
    base: str = ""  # the id in the file, for a variant of a swept stage

    @property
    def upstream(self) -> list[str]:
        ids: list[str] = []
        for bound in self.inputs.values():
            for ref in bound if isinstance(bound, list) else [bound]:
                if ref.stage not in ids:
                    ids.append(ref.stage)
        return ids


@dataclass
class Pipeline:
    name: str
    path: Path
    cache_dir: Path
    output_dir: Path
    stages: dict[str, StageNode]
    order: list[str]
    plugins: list[str] = field(default_factory=list)
    description: str = ""
    variants: dict[str, list[str]] = field(default_factory=dict)  # swept stage id -> its variants' ids
    overrides: dict[str, Any] = field(default_factory=dict)  # the ``--set`` overrides applied: key -> value
    executor: dict[str, Any] = field(default_factory=dict)  # the config's ``executor:`` (kind + options)
    inputs: str = "stat"  # the config's ``inputs:``: "hash" checks outside files' content every run (pipeline/inputs.py)
    #: the plugins this pipeline was validated with, and runs with: the manager it was loaded with,
    #: or one derived from it with the config's ``plugins:`` added (``PluginManager.derive``)
    plugin_manager: PluginManager | None = field(default=None, repr=False, compare=False)

    def resolve(self, stage_id: str) -> list[str]:
        """The stage ids a name stands for: itself, or every variant of a swept stage; [] if unknown."""
        if stage_id in self.stages:
            return [stage_id]
        return list(self.variants.get(stage_id, []))

    def downstream(self, stage_id: str) -> set[str]:
        """Every stage that depends on ``stage_id``, directly or not (all variants' for a swept stage)."""
        out: set[str] = set()
        frontier = self.resolve(stage_id)
        if stage_id not in self.stages:
            out |= set(frontier)
        while frontier:
            current = frontier.pop()
            for node in self.stages.values():
                if current in node.upstream and node.id not in out:
                    out.add(node.id)
                    frontier.append(node.id)
        return out

    def upstream_closure(self, stage_id: str) -> set[str]:
        """``stage_id`` and every stage it depends on."""
        out = set(self.resolve(stage_id))
        frontier = list(out)
        while frontier:
            for up in self.stages[frontier.pop()].upstream:
                if up not in out:
                    out.add(up)
                    frontier.append(up)
        return out
