"""Stages of the narmax plugin: `narmax.regressors`, `narmax.ope`, `narmax.identify`, `narmax.validate`,
`narmax.compare`, `narmax.analyze`.

Thin adapters: typed parameters, the library's results as ``pipeline.Table``
values, and library ``InputError`` s reported as ``DataError`` s. The method
lives in the library modules (``basis/``, ``selection/``, ``estimation/``,
``simulation/``, ``validation/``, ``analysis/``, ``model``, ``export``; see the package's
``__init__``); this is the only module of the plugin that imports the engine.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Annotated, Any, Literal

import polars as pl
from pydantic import Field, PrivateAttr, field_validator, model_validator

from pipeline import DataError, Params, StageContext, Table, data_errors, slice_bounds
from plugins.errors import InputError
from plugins.narmax.analysis.analyze import analyze
from plugins.narmax.analysis.plot import plot_step
from plugins.narmax.basis.exclusion import check_exclude
from plugins.narmax.basis.functions import CandidateFunctions
from plugins.narmax.basis.regressors import (
    MAX_CANDIDATES,
    CandidateSpec,
    FunctionBasis,
    build_regressors,
)
from plugins.narmax.estimation.fused import fused_r_factor
from plugins.narmax.estimation.instrumental import instrument_columns
from plugins.narmax.export import FORMATS, export
from plugins.narmax.identification import identify
from plugins.narmax.identification.results import Results, results
from plugins.narmax.model import (
    MODEL_KIND,
    Model,
    format_models,
    models_from_table,
    models_to_frame,
)
from plugins.narmax.sample_time import KEY as SAMPLE_TIME_KEY
from plugins.narmax.sample_time import table_sample_time
from plugins.narmax.selection.criteria import CRITERIA
from plugins.narmax.selection.outputs import select_from_r
from plugins.narmax.types import (
    ALIAS_TOL,
    GENERATORS,
    CandidateTable,
    Chosen,
    FreeRunSearch,
    HeldOut,
    HeldOutPaired,
    Identified,
    IdentSpec,
    InstrumentalFit,
    LeastSquaresFit,
    NoiseModel,
    NoiseSettings,
    OneStep,
    Rules,
    Strategy,
    Structure,
)
from plugins.narmax.validation.compare import Candidate, Scores, compare
from plugins.narmax.validation.meaning import with_meaning
from plugins.narmax.validation.overlap import overlap_note, with_time
from plugins.narmax.validation.plot import plot_context, plot_validation
from plugins.narmax.validation.training_record import (
    domain_warnings,
    outside_by_episode,
)
from plugins.narmax.validation.validate import (
    MODES,
    ValidationResult,
    ValidationSettings,
    select_validation,
    validate,
)


def models_to_table(models: Sequence[Model] | Model, meta: Mapping[str, Any] | None = None) -> Table:
    """Models as one model table (the published form other plugins' stages write)."""
    return Table(*models_to_frame(models, meta))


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
    time: str | None = Field(
        "t", description="Time column: the model records the time span it was trained on, so narmax.validate "
        "finds validation rows that are training rows by time (absent or null: by step).",
    )
    constant: bool = Field(True, description="Include the constant term '1'.")
    max_candidates: int = Field(
        MAX_CANDIDATES, ge=1, description="Refuse settings expanding to more candidate terms (C(n_base + degree, degree))."
    )
    instruments: list[str] = Field(
        default_factory=list,
        description="Columns carried beside the candidates (not candidates themselves) at `instrument_lags`, for "
        "narmax.ope's `estimator: iv`: the excitation added to the commands (closed loop), or inputs (open loop).",
    )
    instrument_lags: list[int] = Field(
        default_factory=lambda: [1, 2, 3], description="Lags of every instrument column, e.g. [1, 2, 3] for r(k-1..k-3)."
    )
    functions: dict[str, str] = Field(
        default_factory=dict,
        description="New variables from formulas over the table's columns, e.g. {s: 'v*sin(alpha)/d', inv_d: '1/d'} "
        "(numbers, columns, + - * / ^, sin cos tan exp log sqrt abs tanh ...); lagged and multiplied like inputs.",
    )
    function_lags: int | list[int] | None = Field(
        None,
        description="Lags of the functions (as input_lags); null: output_lags for a function reading an output, "
        "else input_lags.",
    )
    exclude: dict[str, list[str]] = Field(
        default_factory=dict,
        description="Per output, variables its model may not read, e.g. {odom_w: [imu_gz]}: every candidate with a "
        "factor of them is left out of that output's selection (narmax.ope, one-step and held-out selection).",
    )

    @field_validator("functions")
    @classmethod
    def _parse_functions(cls, value: dict[str, str]) -> dict[str, str]:
        CandidateFunctions.parse(value)  # ValueError with the function's name and the column
        return value

    @model_validator(mode="after")
    def _check(self) -> RegressorsParams:
        self.spec()  # raises ValueError echoing the bad value
        return self

    @model_validator(mode="after")
    def _check_exclude(self) -> RegressorsParams:
        spec = self.spec()
        check_exclude(self.exclude, spec.outputs, [*spec.outputs, *spec.inputs, *(f for f, _ in spec.functions)])
        return self

    def spec(self) -> CandidateSpec:
        return CandidateSpec.build(
            self.inputs, self.output, self.degree, self.input_lags, self.output_lags, self.constant,
            max_candidates=self.max_candidates, functions=FunctionBasis(self.functions, self.function_lags),
        )


@data_errors(InputError)
def narmax_regressors(inputs: dict, params: RegressorsParams, ctx) -> Table:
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
    regs, time = with_time(data.df, rm.df, params.episode, params.time)
    meta = {**spec.meta(), "kind": REGRESSORS_KIND, "candidates": rm.candidates, "episode": params.episode,
            "dropped_rows": rm.n_dropped, "time": time, **({"exclude": params.exclude} if params.exclude else {})}
    if params.instruments:
        df, names = _carry_instruments(data.df, regs, params, source=f"{ctx.stage_id}: input 'data'")
        return Table(df, {**meta, "instruments": names})
    return Table(regs, meta)


def _carry_instruments(data: pl.DataFrame, out: pl.DataFrame, params: RegressorsParams, source: str):
    """The candidate table with the lagged instrument columns joined on (episode, k)."""
    missing = [c for c in params.instruments if c not in data.columns]
    if missing:
        raise DataError(f"instrument column(s) {missing} not in the data; it has {', '.join(data.columns)} "
                        "(name columns of the data table in `instruments`)", source=source)
    ep = params.episode if params.episode in data.columns else None
    names = instrument_columns(params.instruments, params.instrument_lags)
    pairs = [(c, lag) for c in params.instruments for lag in params.instrument_lags]  # the order of ``names``
    step = pl.int_range(pl.len())

    def shifted(column: str, lag: int) -> pl.Expr:
        expr = pl.col(column).cast(pl.Float64).shift(lag)
        return expr.over(ep) if ep else expr

    lagged = data.select(
        pl.col(ep) if ep else pl.lit(0, dtype=pl.Int64).alias(params.episode),
        (step.over(ep) if ep else step).cast(pl.Int64).alias("k"),
        *[shifted(c, lag).alias(n) for (c, lag), n in zip(pairs, names, strict=True)],
    )
    return out.join(lagged, on=[params.episode, "k"], how="left", maintain_order="left"), names


class NoiseParams(Params):
    """A NARMAX noise model: ``noise: {lags: 2, degree: 1}``."""

    lags: int = Field(ge=1, description="Residual lags e(k-1)..e(k-lags) as candidates, by extended least squares.")
    degree: int = Field(
        1, ge=1, description="Largest degree of a noise term: 1 the linear moving average e(k-j); 2 adds e(k-i)*e(k-j) "
        "and products with every lagged input and output, such as u(k-1)*e(k-2)."
    )
    tol: float = Field(
        1e-4, gt=0, description="Noise model converged when the coefficients change by less than this (relative)."
    )
    max_iter: int = Field(20, ge=1, description="Cap on the noise model's selections plus re-estimations.")

    def settings(self) -> NoiseSettings:
        return NoiseSettings(self.lags, self.degree, self.tol, self.max_iter)


class OneStepSelection(Params):
    """``selection: {method: one_step}``: the stopping rule's choice on the one-step forward path."""

    method: Literal["one_step"] = "one_step"


class FreeRunSelection(Params):
    """``selection: {method: free_run, ...}``: refined by the joint free-run (simulation) error (docs/identification.md)."""

    method: Literal["free_run"] = "free_run"
    min_improvement: float = Field(
        0.01, gt=0, lt=1, description="Add a term only while it lowers the joint simulation error by more than this "
        "fraction.",
    )
    folds: int = Field(
        1, ge=1, description="Score each structure on every fold of episodes with coefficients fitted on the others "
        "(cross-validation; 1: fit and score on all training episodes).",
    )
    refine: bool = Field(False, description="Refine the coefficients on the simulation error (scipy least_squares).")
    start: Literal["one_step", "first_term"] = Field(
        "one_step", description="Start the search from the one-step choice (adding and pruning terms; cannot collapse "
        "below it) or, as before issue 21, from each output's first path term.",
    )


class HeldOutSelection(Params):
    """``selection: {method: held_out, ...}``: the candidate model that simulates best on held-out data."""

    method: Literal["held_out"] = "held_out"
    folds: int = Field(3, ge=2, description="The number of folds.")
    holdout: Literal["auto", "episodes", "blocks"] = Field(
        "auto", description="Hold out whole episodes, or contiguous time blocks of each episode (auto: episodes when "
        "there are at least `folds` of them, else blocks).",
    )
    generators: list[Literal[GENERATORS]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: list(GENERATORS),
        description="Where candidate models come from: one_step (every size along the ERR path), pruned (backward "
        "elimination), noise (the NARMAX selection's process terms), simulation (add/prune search from the best of "
        "those), refined (coefficients refined on the simulation error, kept when the held-out error falls).",
    )
    refine_structures: int = Field(
        1, ge=1, description="With generator refined: how many structures get refined coefficients (the chosen one, "
        "then the best of larger sizes; each costs a refinement per fold).",
    )
    min_improvement: float = Field(
        0.01, gt=0, lt=1, description="The margin of the add/prune search (a fraction of the current error).",
    )
    generator_noise: NoiseParams = Field(
        default_factory=lambda: NoiseParams(lags=2), description="The noise generator's noise model when the stage "
        "has no `noise` (with one, that model's selections are the noise generator's)."
    )


class HeldOutPairedSelection(Params):
    """``selection: {method: held_out_paired, ...}`` (the default): the one-step choice unless a candidate beats it.

    A candidate replaces the one-step choice only when it simulates clearly better on repeated
    held-out time blocks, by a paired comparison (issue 33, docs/identification.md).
    """

    method: Literal["held_out_paired"] = "held_out_paired"
    folds: int | None = Field(
        None, ge=2, description="Time blocks per split (null: 5, or as many as the shortest episode allows).",
    )
    repeats: int | None = Field(
        None, ge=1, description="Splits with shifted block boundaries (null: 2 below 5,000 training rows, else 1).",
    )
    threshold: float = Field(
        1.0, gt=0, description="Standard errors of the paired held-out difference a candidate must beat the one-step "
        "choice by.",
    )
    refine: int | None = Field(
        None, ge=0, description="Structures whose coefficients are refined on the simulation error (null: 3 for a "
        "linear candidate set, else 1; 0: none).",
    )
    generators: list[Literal[GENERATORS]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: list(GENERATORS),
        description="Where candidate models come from, as in held_out (by default all; without noise when "
        "narmax.regressors excludes variables per output, which the noise model ignores).",
    )
    min_improvement: float = Field(
        0.01, gt=0, lt=1, description="The margin of the add/prune search (a fraction of the current error).",
    )
    generator_noise: NoiseParams = Field(
        default_factory=lambda: NoiseParams(lags=2), description="The noise generator's noise model when the stage "
        "has no `noise` (with one, that model's selections are the noise generator's)."
    )


class StructureSelection(Params):
    """``selection: {method: structure}``: iterative OFR restarted from each selected term, sizes by the extended BIC.

    The structure mode (issue 33, docs/identification.md); with a noise model, inside extended least squares.
    """

    method: Literal["structure"] = "structure"


SelectionParams = Annotated[
    HeldOutPairedSelection | OneStepSelection | FreeRunSelection | HeldOutSelection | StructureSelection,
    Field(discriminator="method"),
]


class OpeParams(Params):
    criterion: Literal["err_tol", "n_terms", "aic", "bic", "fpe", "lilc"] = Field(
        "bic", description="Stopping rule: err_tol, n_terms, or an information criterion (global minimum). Default bic: "
        "fewest spurious terms on correlated, coloured-noise and closed-loop data (docs/identification.md)."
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
    noise: NoiseParams | None = Field(
        None, description="A NARMAX noise model, e.g. {lags: 2, degree: 1} (null: a NARX model, no noise terms)."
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
    selection: SelectionParams = Field(
        default_factory=HeldOutPairedSelection,
        description="The strategy, by method: {method: held_out_paired, folds, repeats, threshold, refine, generators, "
        "min_improvement, generator_noise} (the default, issue 33) the one-step choice unless a candidate (one_step "
        "sizes, pruned, noise, simulation search, refined coefficients) simulates clearly better on repeated held-out "
        "time blocks, by a paired comparison; {method: one_step} the stopping rule's choice (the paper's configs "
        "state it); {method: structure} iterative OFR restarted from each selected term, sizes by the extended BIC "
        "(inside extended least squares with a noise model); {method: free_run, "
        "min_improvement, folds, refine, start} refined by the joint free-run error over the training episodes; "
        "{method: held_out, folds, holdout, generators, refine_structures, min_improvement, generator_noise} the "
        "candidate model that simulates best on data held out from its fit (docs/identification.md). A bare "
        "method name is {method: name}.",
    )
    domain: bool = Field(
        True, description="Record each model's training domain (ranges of its regressors and nearest-neighbour "
        "distance quantiles) in its metadata, for the out-of-domain checks of narmax.validate and the simulator.",
    )
    domain_points: int = Field(
        2000, ge=2, le=100_000, description="Training rows kept (evenly spaced) for the domain's nearest-neighbour check."
    )
    estimator: Literal["ls", "iv"] = Field(
        "ls", description="Coefficients of the selected terms: ls (least squares), or iv (instrumental variables from "
        "the instrument columns narmax.regressors carried: consistent where feedback biases least squares).",
    )
    closed_loop_threshold: float = Field(
        0.5, gt=0, le=1, description="Warn when past outputs predict more than this share of what an input's own "
        "past leaves unexplained (a Granger test, significant at 0.1%: the data look closed-loop for it; excite, or "
        "estimate with instruments); 1 disables the check.",
    )
    bootstrap: int = Field(
        0, ge=0, description="Resamples of the block bootstrap for per-term confidence (model table columns "
        "inclusion, ci_low, ci_high; 0: none). Each resample costs one selection on a small R factor "
        "(docs/identification.md).",
    )
    _deprecated: list[str] = PrivateAttr(default_factory=list)

    @model_validator(mode="wrap")
    @classmethod
    def _flat_keys(cls, data: Any, handler) -> OpeParams:
        """The flat spelling of the release before (``selection: held_out``, ``holdout_folds: 5``, ``noise_lags: 2``)."""
        notes: list[str] = []
        if isinstance(data, Mapping):
            data, notes = nest_flat_ope_keys(data)
        out = handler(data)
        out._deprecated = notes
        for note in notes:
            warnings.warn(note, DeprecationWarning, stacklevel=2)
        return out

    @model_validator(mode="after")
    def _check(self) -> OpeParams:
        if self.criterion == "n_terms" and self.n_terms is None:
            raise ValueError("criterion 'n_terms' needs n_terms (an int >= 1)")
        if self.estimator == "iv" and (self.noise or self.selection.method != "one_step"):
            raise ValueError("estimator 'iv' re-estimates a one-step selection without a noise model: set "
                             "selection: one_step and no noise, or estimator: ls")
        if self.noise and self.selection.method == "free_run":
            raise ValueError("a noise model with selection 'free_run' is not supported: a free run has no residuals "
                             "to feed the noise terms; choose one (docs/identification.md)")
        return self

    def rules(self) -> Rules:
        """The stopping and pruning rules."""
        return Rules(self.criterion, self.err_tol, self.n_terms, self.max_terms, self.prune, self.alias_tol)

    def strategy(self) -> Strategy:
        """The strategy value these parameters name."""
        sel, noise = self.selection, self.noise.settings() if self.noise else None
        if isinstance(sel, HeldOutSelection):
            return HeldOut(sel.folds, sel.holdout, tuple(sel.generators), sel.refine_structures, sel.min_improvement,
                           noise, sel.generator_noise.settings())
        if isinstance(sel, HeldOutPairedSelection):
            generators = tuple(sel.generators) if "generators" in sel.model_fields_set else None
            return HeldOutPaired(sel.folds, sel.repeats, sel.threshold, sel.refine, generators, sel.min_improvement,
                                 noise, sel.generator_noise.settings())
        if isinstance(sel, StructureSelection):
            return Structure(noise)
        if isinstance(sel, FreeRunSelection):
            return FreeRunSearch(sel.min_improvement, sel.folds, sel.refine, sel.start)
        return NoiseModel(noise) if noise else OneStep()

    def spec(self, outputs: Sequence[str] | None = None) -> IdentSpec:
        """The identification spec: rules, strategy, estimator and the run's settings."""
        return IdentSpec(self.rules(), self.strategy(), InstrumentalFit() if self.estimator == "iv" else LeastSquaresFit(),
                         tuple(outputs) if outputs is not None else None, self.algorithm, self.chunk_rows,
                         self.bootstrap, self.domain_points if self.domain else None, self.closed_loop_threshold)


#: Flat keys of the release before issue 30 -> (method that reads it, its name there).
FLAT_SELECTION_KEYS = {
    "free_run": {"min_improvement": "min_improvement", "folds": "folds", "refine": "refine", "search_start": "start"},
    "held_out": {"holdout": "holdout", "holdout_folds": "folds", "refine_structures": "refine_structures",
                 "generators": "generators", "min_improvement": "min_improvement"},
    "held_out_paired": {"paired_folds": "folds", "repeats": "repeats", "paired_threshold": "threshold",
                        "paired_refine": "refine", "generators": "generators", "min_improvement": "min_improvement"},
    "one_step": {},
    "structure": {},
}
#: Flat keys issue 33 added (never ignored by another method: an error there, as they were).
PAIRED_ONLY_KEYS = ("paired_folds", "repeats", "paired_threshold", "paired_refine")
#: narmax.ope's selection when none is given.
DEFAULT_METHOD = "held_out_paired"
FLAT_NOISE_KEYS = {"noise_lags": "lags", "noise_degree": "degree", "noise_tol": "tol", "noise_max_iter": "max_iter"}


def _flow(value: Any) -> str:
    """A value in YAML flow style, for the deprecation notes (``{method: held_out, folds: 5}``)."""
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    return "null" if value is None else str(value)


def nest_flat_ope_keys(data: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """``narmax.ope``'s flat parameters in the nested spelling, with a deprecation note naming the new one.

    A method-specific key goes into ``selection`` of the method given (a key only another
    method reads was ignored, and is dropped with the note saying so); ``noise_*`` keys become ``noise`` (with
    ``noise_lags`` > 0), else the held-out noise generator's tolerance and cap, else nothing
    (they were ignored). Data already nested is returned as it is.
    """
    data = dict(data)
    method = data.get("selection", DEFAULT_METHOD)
    flat_sel = [k for k in data if any(k in keys for keys in FLAT_SELECTION_KEYS.values())]
    flat_noise = [k for k in data if k in FLAT_NOISE_KEYS]
    if not flat_sel and not flat_noise:
        if isinstance(method, str):
            data["selection"] = {"method": method}
        return data, []
    if not isinstance(method, str):
        raise ValueError(f"flat parameter(s) {', '.join(flat_sel + flat_noise)} beside a nested selection: write them "
                         "inside selection: {method: ..., ...}")
    paired_only = sorted(k for k in flat_sel if k in PAIRED_ONLY_KEYS)
    if paired_only and method != "held_out_paired":
        raise ValueError(f"{', '.join(paired_only)} only apply to selection held_out_paired; got selection "
                         f"{method!r}: remove them, or set selection: held_out_paired")
    keys = FLAT_SELECTION_KEYS.get(method, {})
    selection = {"method": method}
    ignored = [k for k in flat_sel if k not in keys]  # read by another method only: ignored, as before
    for k in flat_sel:
        value = data.pop(k)
        if k in keys:
            selection[keys[k]] = value
    noise = {FLAT_NOISE_KEYS[k]: data.pop(k) for k in flat_noise}
    new: dict[str, Any] = {"selection": selection}
    if noise.get("lags"):
        new["noise"] = data["noise"] = noise
    elif method in ("held_out", "held_out_paired") and ({"tol", "max_iter"} & set(noise)):
        selection["generator_noise"] = {"lags": 2, **{k: noise[k] for k in ("tol", "max_iter") if k in noise}}
    data["selection"] = selection
    spelled = ", ".join(f"{k}: {_flow(v)}" for k, v in new.items())
    note = (f"narmax.ope: flat parameter(s) {', '.join(flat_sel + flat_noise)} are deprecated and will be removed "
            f"in the next release; write {spelled}"
            + (f" ({', '.join(ignored)} not read by selection {method!r}: remove)" if ignored else ""))
    return data, [note]


@data_errors(InputError)
def narmax_ope(inputs: dict, params: OpeParams, ctx) -> dict[str, Table]:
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
    meta[SAMPLE_TIME_KEY] = table_sample_time(reg.df, meta.get("episode", "episode"), meta.get("time"))
    loop = _model_set(inputs["loop"]) if inputs.get("loop") else None
    data = CandidateTable(reg.df, meta, tuple(outputs), loop)  # lazy: TSQR reads it chunk by chunk in the workers
    spec = params.spec(outputs)
    for note in params._deprecated:
        ctx.warn(note)
    found = identify(data, spec, map_fn=lambda fn, items: ctx.map(fn, items, desc="TSQR chunks"))
    return _tables(results(found, meta, spec), ctx)


def _tables(res: Results, ctx) -> dict[str, Table]:
    """The stage's tables of an identification's results; its metrics and warnings reported."""
    for name, value in res.metrics.items():
        ctx.metric(name, value)
    for note in res.notes:
        ctx.warn(note)
    return {
        "model": models_to_table(res.models, res.shared),
        "path": Table(res.path, {"kind": "narmax.path", "criteria": list(CRITERIA)}),
        "aliases": Table(res.aliases, {"kind": "narmax.aliases"}),
    }


class IdentifyParams(Params):
    """Parameters of ``narmax.identify``: the candidates as in narmax.regressors, the rules as in narmax.ope."""

    regressors: RegressorsParams = Field(description="The candidate set, as narmax.regressors takes it.")
    ope: OpeParams = Field(default_factory=lambda: OpeParams(selection="one_step"), description="Stopping and "
                           "pruning rules, as narmax.ope takes them (the tsqr path: no noise model, one-step "
                           "selection).")
    slice_rows: int = Field(20_000, ge=1, description="Rows of the data per work item (whole episodes: an "
                            "episode longer than this is a slice of its own).")

    @field_validator("ope", mode="before")
    @classmethod
    def _one_step(cls, value: Any) -> Any:
        """narmax.identify selects one-step only: its ope rules default to selection one_step."""
        return {"selection": "one_step", **value} if isinstance(value, Mapping) else value

    @model_validator(mode="after")
    def _check(self) -> IdentifyParams:
        o = self.ope
        if self.regressors.exclude:
            raise ValueError("narmax.identify selects every output from one R factor: it takes no `exclude`; use "
                             "narmax.regressors + narmax.ope for per-output candidates")
        if o.noise or o.selection.method != "one_step" or o.algorithm == "direct":
            raise ValueError("narmax.identify builds a TSQR factor slice by slice: it takes neither a noise model, "
                             "a selection other than one_step nor algorithm direct; use narmax.regressors + "
                             "narmax.ope for those")
        return self


@data_errors(InputError)
def narmax_identify(inputs: dict, params: IdentifyParams, ctx) -> dict[str, Table]:
    """narmax.regressors and narmax.ope's TSQR fused: the candidate matrix never exists beyond one slice."""
    data: Table = inputs["data"]
    # a stored table arrives as a Parquet scan; an in-memory one (tests, notebooks) in one chunk, which
    # polars' streaming run-length encoding needs
    lf = data.df if isinstance(data.df, pl.LazyFrame) else data.df.rechunk().lazy()
    reg, source = params.regressors, f"{ctx.stage_id}: input 'data'"
    spec = reg.spec()
    bounds = slice_bounds(lf, params.slice_rows, by=reg.episode if reg.episode in lf.collect_schema() else None)
    fused = fused_r_factor(lf, bounds, spec, episode=reg.episode, chunk_rows=params.ope.chunk_rows, source=source,
                           map_fn=lambda fn, items: ctx.map(fn, items, desc="fused regressors + TSQR"))
    if fused.dropped:
        per = ", ".join(f"{ep}: {n}" for ep, n in list(fused.dropped.items())[:10])
        ctx.warn(f"dropped {sum(fused.dropped.values())} row(s) whose output or lagged inputs are null, NaN or "
                 f"infinite (per episode: {per}{', ...' if len(fused.dropped) > 10 else ''})")
    outputs = list(spec.outputs)
    unknown = [o for o in params.ope.outputs or [] if o not in outputs]
    if unknown:
        raise DataError(f"unknown output(s) {unknown}; the candidate set has {outputs}", source=source)
    ctx.metric("rows", fused.rows)
    ctx.metric("candidates", len(fused.candidates))
    ctx.metric("slices", len(bounds))
    selections = select_from_r(fused.r, fused.candidates, outputs, fused.rows, params.ope.rules(),
                               only=params.ope.outputs)
    meta = {**spec.meta(), "candidates": fused.candidates, "episode": reg.episode,
            SAMPLE_TIME_KEY: table_sample_time(lf, reg.episode, reg.time)}
    found = Identified(Chosen(selections), {})
    return _tables(results(found, meta, params.ope.spec()), ctx)


_POSITION = "__narmax_validate_k__"


class EpisodeSplit(Params):
    """A validation split by fraction: ``{fraction: 0.5, part: last, by: rows}``."""

    fraction: float = Field(0.5, gt=0.0, le=1.0, description="Share of the data used for validation.")
    part: Literal["first", "last"] = Field("last", description="Validate on the first or the last part.")
    by: Literal["episodes", "rows"] = Field(
        "episodes",
        description=(
            "'episodes': that share of whole episodes, in order of first appearance (separate runs); "
            "'rows': that share of every episode's rows (the second half of one long recording)."
        ),
    )


class ValidateParams(Params):
    """Parameters of ``narmax.validate``."""

    mode: Literal["one_step", "free_run", "both", "k_step"] = Field(
        "both",
        description=(
            "one_step: every regressor from the data; free_run: the models fed their own past outputs, "
            "reset from real data at the start of each episode; both; k_step: each sample predicted by a free "
            "run started k steps before it."
        ),
    )
    k: int = Field(5, ge=1, description="For mode k_step: the prediction horizon in steps.")
    episodes: list[int | str] | EpisodeSplit | None = Field(
        None,
        description=(
            "The validation split: null for every row, a list of episode ids, or "
            "{fraction: 0.5, part: last, by: episodes|rows}."
        ),
    )
    episode: str | None = Field(
        "episode", description="The episode column; null when the data is one recording."
    )
    reference: dict[str, str] | None = Field(
        None,
        description=(
            "Output -> another column to compare the predictions with too, e.g. {omega: omega_hw} "
            "for the Spearman correlation with the hard-wired controller (paper, section 3.4.1)."
        ),
    )
    correlation_tests: bool = Field(
        True, description="Run Billings' correlation tests on the one-step residuals."
    )
    max_lag: int = Field(20, ge=1, description="Largest lag of the correlation tests.")
    plot: bool = Field(True, description="Draw real vs predicted values over the chained episodes (PNG): time on the "
                       "x axis (the `time` column), the inputs in a last panel, each prediction's fit % in the legend.")
    time: str | None = Field("t", description="The time column, for the plot's x axis (absent or null: sample number).")
    domain_warn: float = Field(
        0.1, ge=0, le=1, description="Warn when an episode has more than this share of its steps outside the "
        "model's recorded training domain (the `domain` output has every episode's share).",
    )

    @model_validator(mode="after")
    def _list_needs_episode_column(self) -> ValidateParams:
        if self.episode is None and isinstance(self.episodes, list):
            raise ValueError("a list of validation episodes needs an episode column (episode is null)")
        if self.episode is None and isinstance(self.episodes, EpisodeSplit) and self.episodes.by == "episodes":
            raise ValueError("episode is null: split with {by: rows}, or name the episode column")
        return self


@data_errors(InputError)
def narmax_validate(inputs: dict[str, Any], params: ValidateParams, ctx: StageContext) -> dict[str, Table | pl.DataFrame]:
    """Validate the model set on the data's validation episodes."""
    models = _model_set(inputs["models"])
    df = _validation_rows(inputs["data"], params)
    modes = MODES if params.mode == "both" else (params.mode,)
    for name, m in models.items():
        note = overlap_note(m.meta.get("trained_on"), df, params.episode, _POSITION, model=f"the model of {name!r}")
        if note:
            ctx.warn(note)
            break  # one warning: the models of a set share their training data
    try:
        settings = ValidationSettings(modes=modes, reference=params.reference, correlation_tests=params.correlation_tests,
                                      max_lag=params.max_lag, k=params.k)
        result = validate(models, df, settings, episode=params.episode, position=_POSITION)
    except ValueError as exc:  # a model set that cannot be simulated, a bad reference
        raise DataError(str(exc), source="models") from None
    result = with_meaning(result, models)  # worse than the mean? a free run that ran away?
    for note in result.notes:
        ctx.warn(note)
    ctx.metric("validation_rows", df.height)
    _validation_metrics(result, ctx)
    plot = _validation_plot(result, models, df, params, ctx)
    meta = {"kind": "narmax.validation", "outputs": list(models), "modes": list(modes)}
    domain = outside_by_episode(df, models, params.episode)
    for (output,), group in domain.group_by(["output"], maintain_order=True):
        ctx.metric(f"{output}.outside_domain", float((group["outside_domain"] * group["steps"]).sum() / group["steps"].sum()))
    for warning in domain_warnings(domain, params.domain_warn, "validation episodes"):
        ctx.warn(warning)
    return {
        "metrics": Table(result.metrics, meta),
        "per_episode": Table(result.per_episode, meta),
        "predictions": Table(result.predictions, meta),
        "residual_tests": Table(result.residual_tests, meta),
        "plot": Table(plot, meta, files=("path",)),
        "domain": Table(domain, meta),
    }


def _validation_rows(data: Table, params: ValidateParams) -> pl.DataFrame:
    """The data's validation rows, each with its step in its episode (``_POSITION``) from before the split."""
    if params.episode is not None and params.episode not in data.df.columns:
        raise DataError(
            f"no episode column {params.episode!r}; columns: {', '.join(data.df.columns)} "
            "(set episode: null for a table that is one recording)",
            source="data",
        )
    # remember each row's step in its episode before the split keeps only part of it
    group = pl.lit(0) if params.episode is None else pl.col(params.episode)
    full = data.df.with_columns(pl.int_range(pl.len()).over(group).alias(_POSITION))
    split = params.episodes
    if isinstance(split, EpisodeSplit):
        return select_validation(full, params.episode, fraction=split.fraction, part=split.part, by=split.by)
    return select_validation(full, params.episode, episodes=split)


def _validation_metrics(result: ValidationResult, ctx: StageContext) -> None:
    """The stage's metrics: segments, each output's and mode's scores, failed residual tests."""
    ctx.metric("segments", result.segments)
    for row in result.metrics.iter_rows(named=True):
        if row["against"] == row["output"]:
            for name in ("mae", "rrse", "fit", "r2", "spearman"):
                ctx.metric(f"{row['output']}.{row['mode']}.{name}", row[name])
        else:
            ctx.metric(f"{row['output']}.{row['mode']}.spearman_vs_{row['against']}", row["spearman"])
    if result.residual_tests.height:
        failed = result.residual_tests.filter(~pl.col("passed"))
        ctx.metric("residual_tests_failed", failed.height)


def _validation_plot(
    result: ValidationResult, models: dict[str, Model], df: pl.DataFrame, params: ValidateParams, ctx: StageContext
) -> pl.DataFrame:
    """The plot output: the path of the real-vs-predicted figure, or no row (no plot asked, nothing predicted)."""
    if not (params.plot and result.predictions.height):
        return pl.DataFrame(schema={"path": pl.String})
    inputs = [n for m in models.values() for n, _ in m.process().regressors if n not in models]
    context = plot_context(df, params.episode, _POSITION, params.time, list(dict.fromkeys(inputs)))
    path = plot_validation(result.predictions, ctx.files_dir / "validation.png",
                           title=f"{ctx.stage_id}: real vs predicted", context=context)
    return pl.DataFrame({"path": [str(path.resolve())]})


def _model_set(tables: list[Table] | Table) -> dict[str, Model]:
    """Merge the model tables into one set; an output may be modelled only once."""
    if isinstance(tables, Table):
        tables = [tables]
    models: dict[str, Model] = {}
    for i, table in enumerate(tables):
        for out, model in models_from_table(table).items():
            if out in models:
                raise DataError(f"output {out!r} is modelled twice (in models[{i}] and an earlier table)", source=f"models[{i}]")
            models[out] = model
    if not models:
        raise DataError("no models to validate", source="models")
    return models


def format_model_table(table: Any) -> str | None:
    """A model table as its equations (``pipe show``); None for any other table."""
    if isinstance(table, Table) and table.meta.get("kind") == MODEL_KIND:
        return format_models(table)
    return None


def export_model_table(table: Table, format: str) -> str | None:
    """A model table in an export format (``pipe export``); None for other tables and formats.

    Only the process model is exported: rows with ``kind == "noise"`` (NARMAX
    noise terms, which need the unobservable residuals) are left out.
    """
    if table.meta.get("kind") != MODEL_KIND or format not in FORMATS:
        return None
    df = table.df
    if "kind" in df.columns:
        df = df.filter(pl.col("kind") != "noise")
    shared = {k: v for k, v in table.meta.items() if k not in ("kind", "outputs", "per_output")}
    try:
        return export(models_from_table(table.with_df(df)), format, shared)
    except (InputError, ValueError) as exc:
        raise DataError(f"cannot export the model as {format}: {exc}", source=table.source or "model table") from None


class CompareParams(Params):
    """Parameters of ``narmax.compare``."""

    sort_by: list[str] = Field(
        default_factory=list,
        description="Columns to sort the rows by, e.g. [output, free_run.rmse] (empty: input order).",
    )
    descending: bool = Field(False, description="Sort in descending order (e.g. for r2).")


def narmax_compare(inputs: dict[str, Any], params: CompareParams, ctx: StageContext) -> Table:
    """Compare model tables (typically the variants of a sweep) and their validation metrics."""
    candidates = []
    for i, table in enumerate(inputs["models"]):
        label = table.source or f"models[{i}]"
        if table.meta.get("kind") != MODEL_KIND:
            raise DataError(f"not a model table (kind {table.meta.get('kind')!r})", source=label)
        df = table.df.filter(pl.col("kind") != "noise") if "kind" in table.df.columns else table.df
        candidates.append(Candidate(label, models_from_table(table.with_df(df)), dict(table.variant),
                                    table.meta.get("criterion")))
    scores = [Scores(t.source or f"metrics[{i}]", t.df, dict(t.variant))
              for i, t in enumerate(inputs.get("metrics") or [])]
    df = compare(candidates, scores)
    unknown = [c for c in params.sort_by if c not in df.columns]
    if unknown:
        raise DataError(f"cannot sort by {', '.join(unknown)}; columns: {', '.join(df.columns)}", source="sort_by")
    if params.sort_by:
        df = df.sort(params.sort_by, descending=params.descending, nulls_last=True)
    ctx.metric("models", len(candidates))
    return Table(df, {"kind": "narmax.comparison"})


class AnalyzeParams(Params):
    """Parameters of ``narmax.analyze``."""

    operating_point: dict[str, float] = Field(
        default_factory=dict, description="Input levels to linearise at (default: each input's training mean "
        "from the model's domain, else 0); outputs named here start the search for the equilibrium.",
    )
    step: dict[str, float] = Field(
        default_factory=dict, description="Step size per input (default: a tenth of its training range, else 1); "
        "the response is reported per unit of the step.",
    )
    steps: int = Field(0, ge=0, description="Length of the step response (0: five of the slowest time constants).")
    sample_time: float | None = Field(
        None, gt=0, description="Seconds per step (default: the model's sample_time; none: times in steps).")
    plot: bool = Field(True, description="Draw the step responses (PNG).")


@data_errors(InputError)
def narmax_analyze(inputs: dict[str, Any], params: AnalyzeParams, ctx: StageContext) -> dict[str, Table]:
    """Linearised poles, time constants, damping, static gains, stability and step responses of a model set."""
    models = _model_set(inputs["models"])
    dt = params.sample_time or next((m.meta.get(SAMPLE_TIME_KEY) for m in models.values()
                                     if m.meta.get(SAMPLE_TIME_KEY)), None)
    try:
        result = analyze(models, params.operating_point, params.step, params.steps, dt)
    except ValueError as exc:  # a variable the models do not read
        raise DataError(str(exc), source="operating_point/step") from None
    for (name, value) in result.metrics.items():
        ctx.metric(name, value)
    for note in result.notes:
        ctx.warn(note)
    plot = pl.DataFrame(schema={"path": pl.String})
    if params.plot and result.step.height:
        path = plot_step(result.step, result.gain_map, ctx.files_dir / "step_response.png",
                         time_unit="s" if dt else "steps", title=f"{ctx.stage_id}: step responses")
        plot = pl.DataFrame({"path": [str(path.resolve())]})
    meta = {"kind": "narmax.analysis", "outputs": list(models), SAMPLE_TIME_KEY: dt}
    return {"poles": Table(result.poles, meta), "gains": Table(result.gains, meta), "step": Table(result.step, meta),
            "plot": Table(plot, meta, files=("path",))}
