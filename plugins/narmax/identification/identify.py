"""``identify(data, spec) -> Identified``: the strategy, then the estimator, bootstrap and the data checks.

The one entry point of identification for the stage (``narmax.ope``) and the array API
(``plugins.narmax.NARX``) alike, so both give the same model from the same data. Each step reads
only what its value says: the strategy module its ``spec.strategy`` (``STRATEGIES``), the
estimator ``spec.estimator``; nothing here branches on a flag deep inside.
"""

from __future__ import annotations

from dataclasses import replace

import polars as pl

from plugins.errors import InputError
from plugins.narmax.basis.exclusion import violations
from plugins.narmax.identification import (
    held_out,
    held_out_paired,
    noise_model,
    one_step,
    simulation_search,
    structure,
)
from plugins.narmax.identification.estimators import estimate
from plugins.narmax.identification.protocol import MapFn, Strategy
from plugins.narmax.selection.bootstrap import confidence
from plugins.narmax.types import (
    CandidateTable,
    FreeRunSearch,
    HeldOut,
    HeldOutPaired,
    Identified,
    IdentSpec,
    NoiseModel,
    OneStep,
    Structure,
)
from plugins.narmax.validation.closed_loop import closed_loop_message
from plugins.narmax.validation.feedback import granger_check
from plugins.narmax.validation.meaning import output_ranges
from plugins.narmax.validation.overlap import trained_ranges

#: The module behind each strategy value.
STRATEGIES: dict[type, Strategy] = {
    OneStep: one_step.choose,
    NoiseModel: noise_model.choose,
    FreeRunSearch: simulation_search.choose,
    HeldOut: held_out.choose,
    HeldOutPaired: held_out_paired.choose,
    Structure: structure.choose,
}


def identify(data: CandidateTable, spec: IdentSpec, *, map_fn: MapFn | None = None) -> Identified:
    """Identify one model per output of ``data`` as ``spec`` says (see the module docstring).

    ``map_fn`` runs the TSQR chunks of a one-step selection on the caller's executor.
    """
    df = data.df
    trained = {"trained_on": trained_ranges(df, data.episode, data.meta.get("time"))}
    if isinstance(df, pl.LazyFrame) and not isinstance(spec.strategy, OneStep):
        df = df.collect()  # the noise model and the simulation searches read the whole table
        data = replace(data, df=df)
    chosen = STRATEGIES[type(spec.strategy)](data, spec, map_fn)
    conf = None
    if spec.bootstrap:
        frame = df.collect() if isinstance(df, pl.LazyFrame) else df
        conf = confidence(frame, data.candidates, {s.output: list(s.terms) for s in chosen.selections}, spec.rules,
                          spec.bootstrap, episode=data.episode, chunk_rows=spec.chunk_rows)
    selections, notes, metrics = estimate(data, chosen.selections, spec.estimator)
    metrics = {**chosen.metrics, **metrics}
    bad = violations({s.output: s.terms for s in selections}, data.meta.get("exclude") or {})
    if bad:
        raise InputError(f"selected terms read variables excluded for their output ({'; '.join(bad[:5])}): this "
                         "path (a noise model, or the held-out noise generator) ignores narmax.regressors' exclude; "
                         "leave it out, or drop the noise model", source="regressors")
    if spec.closed_loop_threshold < 1:  # docs/identification.md, "Closed-loop data"
        for share in granger_check(df, data.meta, spec.closed_loop_threshold):
            metrics[f"closed_loop.{share.regressor}"] = share.explained
            notes.append(closed_loop_message(share, spec.closed_loop_threshold))
    return Identified(replace(chosen, selections=selections), {**chosen.extra, **trained}, notes, metrics, conf,
                      ranges=output_ranges(df, list(data.outputs)),
                      domain_frame=df if spec.domain_points is not None else None)
