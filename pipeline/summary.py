"""One stage's line of the run summary, built from its cache entry's manifest.

Shared by the runner and the warm rerun (``pipeline/warm.py``), so that a run
replayed from the last run's record prints the same table and summary as one
that loaded every plugin: the summary is a function of the entries, not of the
path that found them.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any


def stage_result(stage_id: str, stage_type: str, variant: Mapping[str, Any], key: str, entry_dir: Path,
                 manifest: Mapping[str, Any], *, cached: bool, seconds: float,
                 damage: str | None = None, notes: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """``{"id", "type", "status", "seconds", "key", "outputs", "metrics", "warnings", ...}`` of one stage."""
    result = {
        "id": stage_id,
        "type": stage_type,
        "status": "hit" if cached else "run",
        **({"variant": dict(variant)} if variant else {}),
        "seconds": round(seconds, 3),
        "key": key,
        "outputs": {name: {"path": str(output_path(entry_dir, manifest, name)),
                           "rows": manifest["rows"].get(name)}
                    for name in manifest["outputs"]},
        "metrics": manifest.get("metrics", {}),
        "warnings": [*([damage] if damage else []), *notes, *manifest.get("warnings", [])],
    }
    if cached:
        result["run_seconds"] = manifest.get("seconds")
    return result


def output_path(entry_dir: Path, manifest: Mapping[str, Any], name: str) -> Path:
    """Where output ``name`` is stored: ``<name>.parquet``, or its folder of parts (``<name>.parts``)."""
    if name in (manifest.get("parts") or {}):
        return entry_dir / f"{name}.parts"
    return entry_dir / f"{name}.parquet"
