"""An :class:`~plugins.narmax.types.Identified` as models, the shared metadata, the path and the aliases.

What ``narmax.ope`` stores (``model``, ``path``, ``aliases``) and ``NARX.model`` holds, built once,
with the warnings and metrics the selections carry. The shared metadata's keys keep one order (the
candidate set's, then the rules', then what the strategy added), so equal runs store equal bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import polars as pl

from plugins.narmax.model import Model
from plugins.narmax.sample_time import KEY as SAMPLE_TIME_KEY
from plugins.narmax.selection.select import ALIAS_SCHEMA, PATH_SCHEMA
from plugins.narmax.types import FreeRunSearch, Identified, IdentSpec, NoiseSettings
from plugins.narmax.validation.training_record import DOMAIN_KEY, model_domains

#: Keys of the candidate table's metadata that every model records.
CANDIDATE_KEYS = ("inputs", "input_lags", "output_lags", "degree", "constant", "functions", "function_lags",
                  SAMPLE_TIME_KEY)


@dataclass(frozen=True)
class Results:
    """The models with their shared metadata, the criterion path and the aliases, and what to report."""

    models: list[Model]
    shared: dict[str, Any]
    path: pl.DataFrame
    aliases: pl.DataFrame
    notes: list[str] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)


def shared_meta(meta: Mapping[str, Any], spec: IdentSpec, extra: Mapping[str, Any],
                noise: NoiseSettings | None) -> dict[str, Any]:
    """The model table's shared metadata: candidate set, rules, strategy additions, noise settings."""
    rules, strategy = spec.rules, spec.strategy
    shared = {k: meta[k] for k in CANDIDATE_KEYS if k in meta}
    shared.update(criterion=rules.criterion, prune=rules.prune,
                  **({"selection": "free_run", "refine": strategy.refine} if isinstance(strategy, FreeRunSearch)
                     else {}),
                  **extra,
                  **({"err_tol": rules.err_tol} if rules.criterion == "err_tol" else {}),
                  **({"n_terms_param": rules.n_terms} if rules.criterion == "n_terms" else {}),
                  max_terms=rules.max_terms, n_candidates=len(meta["candidates"]),
                  **({"noise_lags": noise.lags, "noise_degree": noise.degree, "noise_tol": noise.tol,
                      "noise_max_iter": noise.max_iter} if noise else {}))
    return shared


def _models(found: Identified, notes: list[str], metrics: dict[str, Any]) -> list[Model]:
    """One model per selection, its noise fit and training range in its metadata; warnings and metrics collected."""
    models = []
    notes.extend(dict.fromkeys(w for s in found.selections for w in s.warnings))  # a search's warning: on every output
    for s in found.selections:
        fit = found.chosen.fits.get(s.output)
        if fit is not None:
            metrics.update({f"{s.output}.{name}": value for name, value in fit.meta().items()})
        for a in s.aliases:
            what = "is a zero column" if a["alias_of"] is None else f"= {a['combination']}"
            notes.append(f"output {s.output!r}: candidate {a['term']} skipped, numerically dependent: {what}")
        metrics[f"{s.output}.n_terms"] = len(s.terms)
        metrics[f"{s.output}.unexplained"] = s.unexplained
        c = (found.conf or {}).get(s.output, {})
        models.append(
            Model(s.output, tuple(s.terms), s.coefficients, s.std_errors, s.err,
                  meta={**s.meta(), **(fit.meta() if fit else {}), **(found.ranges or {}).get(s.output, {})},
                  inclusion=c.get("inclusion"), ci_low=c.get("ci_low"), ci_high=c.get("ci_high"))
        )
    return models


def results(found: Identified, meta: Mapping[str, Any], spec: IdentSpec) -> Results:
    """The tables' contents of ``found`` (identified from the candidate table with metadata ``meta``)."""
    notes, metrics = list(found.notes), dict(found.metrics)
    models = _models(found, notes, metrics)
    if found.domain_frame is not None:
        domains = model_domains(found.domain_frame, models, max_points=spec.domain_points,
                                episode=meta.get("episode", "episode"))
        models = [m.replace(meta={**m.meta, DOMAIN_KEY: domains[m.output].to_meta()}) if m.output in domains else m
                  for m in models]
    shared = shared_meta(meta, spec, found.extra, found.chosen.noise)
    scored = "held_out_generator" in found.extra  # held_out: the candidates' scores
    schema = {**PATH_SCHEMA, "held_out_error": pl.Float64} if scored else PATH_SCHEMA
    path = pl.DataFrame([{"held_out_error": None, **r} if scored else r for s in found.selections for r in s.path],
                        schema=schema)
    aliases = pl.DataFrame([a for s in found.selections for a in s.aliases], schema=ALIAS_SCHEMA)
    return Results(models, shared, path, aliases, notes, metrics)
