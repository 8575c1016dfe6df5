"""Stages ``narmax.regressors`` and ``narmax.ope``, and the model table's printed form."""

from __future__ import annotations

from typing import Literal

import polars as pl
from pydantic import Field, model_validator

from pipeline import DataError, Params, StageSpec, Table, hookimpl
from plugins.narmax.criteria import CRITERIA
from plugins.narmax.frols import ALIAS_TOL
from plugins.narmax.model import MODEL_KIND, Model, format_models, models_to_table
from plugins.narmax.ope import ALIAS_SCHEMA, PATH_SCHEMA, identify
from plugins.narmax.regressors import MAX_CANDIDATES, CandidateSpec, build_regressors

REGRESSORS_KIND = "narmax.regressors"


class RegressorsParams(Params):
    inputs: list[str] = Field(default_factory=list, description="Input columns u_i (e.g. u1..u11 or d, alpha, beta).")
    output: str | list[str] = Field(
        description="Output column, or a list of outputs (MIMO: every output's lags are candidates of every output)."
    )
    degree: int = Field(2, ge=1, description="Degree l of the polynomial expansion.")
    input_lags: int | list[int] = Field(
        0, description="n_u meaning input lags 0..n_u, or an explicit list such as [1]."
    )
    output_lags: int | list[int] = Field(
        0, description="n_y meaning output lags 1..n_y (0: no output terms), or an explicit list."
    )
    episode: str = Field(
        "episode", description="Column separating episodes; lags never cross it. Absent: one episode."
    )
    constant: bool = Field(True, description="Include the constant term '1'.")
    max_candidates: int = Field(
        MAX_CANDIDATES, ge=1, description="Refuse settings expanding to more candidate terms (C(n_base + degree, degree))."
    )

    @model_validator(mode="after")
    def _check(self) -> RegressorsParams:
        self.spec()  # raises ValueError echoing the bad value
        return self

    def spec(self) -> CandidateSpec:
        return CandidateSpec.build(
            self.inputs, self.output, self.degree, self.input_lags, self.output_lags, self.constant,
            max_candidates=self.max_candidates,
        )


def run_regressors(inputs: dict, params: RegressorsParams, ctx) -> Table:
    """Candidate term matrix: episode, k, the outputs, one float64 column per candidate term."""
    data: Table = inputs["data"]
    spec = params.spec()
    rm = build_regressors(data.df, spec, episode=params.episode, source=f"{ctx.stage_id}: input 'data'")
    if rm.n_dropped:
        per = ", ".join(f"{ep}: {n}" for ep, n in list(rm.dropped_episodes.items())[:10])
        ctx.warn(
            f"dropped {rm.n_dropped} row(s) whose output or lagged inputs are null, NaN or infinite "
            f"(per episode: {per}{', ...' if len(rm.dropped_episodes) > 10 else ''})"
        )
    if rm.df.height == 0:
        raise DataError("no usable rows left (episodes shorter than the largest lag, or all missing)",
                        source=f"{ctx.stage_id}: input 'data'")
    ctx.metric("rows", rm.df.height)
    ctx.metric("candidates", len(rm.candidates))
    ctx.metric("dropped_rows", rm.n_dropped)
    meta = {**spec.meta(), "kind": REGRESSORS_KIND, "candidates": rm.candidates, "episode": params.episode,
            "dropped_rows": rm.n_dropped}
    return Table(rm.df, meta)


class OpeParams(Params):
    criterion: Literal["err_tol", "n_terms", "aic", "bic", "fpe", "lilc"] = Field(
        "aic", description="Stopping rule: err_tol, n_terms, or an information criterion (global minimum)."
    )
    err_tol: float = Field(
        1e-3, gt=0, lt=1, description="For criterion err_tol: stop once 1 - sum(ERR) <= err_tol."
    )
    n_terms: int | None = Field(None, ge=1, description="For criterion n_terms: the number of terms.")
    max_terms: int = Field(
        30, ge=1, description="Longest forward path (criteria take the minimum over 1..max_terms; never a silent cap)."
    )
    prune: Literal["none", "backward"] = Field(
        "none", description="After the forward pass: none, or backward elimination (keeps the better subset per size)."
    )
    chunk_rows: int = Field(50_000, ge=1, description="Rows per TSQR chunk (memory O(chunk_rows * M)).")
    algorithm: Literal["auto", "tsqr", "direct"] = Field(
        "auto",
        description="Forward pass: tsqr (R factor of [X Y], chunked, shared by all outputs), direct (one read-only "
        "pass over the candidate matrix per term), auto (the cheaper; both agree to round-off).",
    )
    alias_tol: float = Field(
        ALIAS_TOL, gt=0, lt=1e-3, description="Relative remainder below which a candidate is a dependent alias."
    )
    outputs: list[str] | None = Field(None, description="Outputs to identify (default: all of the regressor table's).")

    @model_validator(mode="after")
    def _check(self) -> OpeParams:
        if self.criterion == "n_terms" and self.n_terms is None:
            raise ValueError("criterion 'n_terms' needs n_terms (an int >= 1)")
        return self


def run_ope(inputs: dict, params: OpeParams, ctx) -> dict[str, Table]:
    """FROLS/ERR term selection and least-squares coefficients, from a TSQR of the candidate matrix."""
    reg: Table = inputs["regressors"]
    source = f"{ctx.stage_id}: input 'regressors'"
    meta = dict(reg.meta)
    if "candidates" not in meta or "outputs" not in meta:
        raise DataError("not a narmax.regressors table (metadata lacks candidates/outputs)", source=source)
    outputs = params.outputs or list(meta["outputs"])
    unknown = [o for o in outputs if o not in meta["outputs"]]
    if unknown:
        raise DataError(f"unknown output(s) {unknown}; the table has {meta['outputs']}", source=source)
    selections = identify(
        reg.df,
        meta["candidates"],
        outputs,
        chunk_rows=params.chunk_rows,
        algorithm=params.algorithm,
        map_fn=lambda fn, items: ctx.map(fn, items, desc="TSQR chunks"),
        criterion=params.criterion,
        err_tol=params.err_tol,
        n_terms=params.n_terms,
        max_terms=params.max_terms,
        prune=params.prune,
        alias_tol=params.alias_tol,
    )
    models = []
    for s in selections:
        for w in s.warnings:
            ctx.warn(w)
        for a in s.aliases:
            what = "is a zero column" if a["alias_of"] is None else f"= {a['combination']}"
            ctx.warn(f"output {s.output!r}: candidate {a['term']} skipped, numerically dependent: {what}")
        ctx.metric(f"{s.output}.n_terms", len(s.terms))
        ctx.metric(f"{s.output}.unexplained", s.unexplained)
        models.append(
            Model(s.output, tuple(s.terms), s.coefficients, s.std_errors, s.err, meta=s.meta())
        )
    shared = {k: meta[k] for k in ("inputs", "input_lags", "output_lags", "degree", "constant") if k in meta}
    shared.update(criterion=params.criterion, prune=params.prune,
                  **({"err_tol": params.err_tol} if params.criterion == "err_tol" else {}),
                  **({"n_terms_param": params.n_terms} if params.criterion == "n_terms" else {}),
                  max_terms=params.max_terms, n_candidates=len(meta["candidates"]))
    model = models_to_table(models, shared)
    path = pl.DataFrame([r for s in selections for r in s.path], schema=PATH_SCHEMA)
    aliases = pl.DataFrame([a for s in selections for a in s.aliases], schema=ALIAS_SCHEMA)
    return {
        "model": model,
        "path": Table(path, {"kind": "narmax.path", "criteria": list(CRITERIA)}),
        "aliases": Table(aliases, {"kind": "narmax.aliases"}),
    }


@hookimpl
def pipe_register_stages(register):
    register(
        StageSpec(
            name="narmax.regressors",
            func=run_regressors,
            params=RegressorsParams,
            inputs=("data",),
            outputs=("regressors",),
            version="1",
            doc="Candidate polynomial NARX terms per row (lags within episodes; rows with missing values dropped).",
        )
    )
    register(
        StageSpec(
            name="narmax.ope",
            func=run_ope,
            params=OpeParams,
            inputs=("regressors",),
            outputs=("model", "path", "aliases"),
            version="1",
            doc="Orthogonal parameter estimation (FROLS/ERR, on the data or a TSQR R factor): model table, criterion path, aliases.",
        )
    )


@hookimpl
def pipe_format_table(table):
    if isinstance(table, Table) and table.meta.get("kind") == MODEL_KIND:
        return format_models(table)
    return None
