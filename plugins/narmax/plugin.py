"""Built-in plugin: registers the narmax stages, and the model table's formatter and exporter (registration only)."""

from pipeline import Input, Partitioned, StageSpec, hookimpl
from plugins.narmax.stages import (
    AnalyzeParams,
    CompareParams,
    IdentifyParams,
    OpeParams,
    RegressorsParams,
    ValidateParams,
    export_model_table,
    format_model_table,
    narmax_analyze,
    narmax_compare,
    narmax_identify,
    narmax_ope,
    narmax_regressors,
    narmax_validate,
)


@hookimpl
def pipe_register_stages(register):
    register(_regressors_spec())
    register(_ope_spec())
    register(_identify_spec())
    register(_validate_spec())
    register(_compare_spec())
    register(_analyze_spec())


def _regressors_spec() -> StageSpec:
    return StageSpec(
        name="narmax.regressors",
        func=narmax_regressors,
        params=RegressorsParams,
        inputs=("data",),
        outputs=("regressors",),
        version="1",
        # lags never cross an episode: slices of whole episodes give the same rows
        partition=Partitioned("data", rows=20_000, by=lambda params: params.episode,
                              sum_metrics=("rows", "dropped_rows"), sum_meta=("dropped_rows",)),
        doc="Candidate polynomial NARX terms per row (lags within episodes; rows with missing values dropped).",
    )


def _ope_spec() -> StageSpec:
    return StageSpec(
        name="narmax.ope",
        func=narmax_ope,
        params=OpeParams,
        inputs=(
            Input("regressors", lazy=True, doc="a narmax.regressors table (read chunk by chunk by TSQR; "
                  "whole by the direct algorithm, the noise model and free-run selection)"),
            Input("loop", many=True, optional=True,
                  doc="fixed models (e.g. a controller) that close the loop in selection: free_run"),
        ),
        outputs=("model", "path", "aliases"),
        version="1",
        doc="Orthogonal parameter estimation (FROLS/ERR, on the data or a TSQR R factor): model table, criterion path, aliases.",
    )


def _identify_spec() -> StageSpec:
    return StageSpec(
        name="narmax.identify",
        func=narmax_identify,
        params=IdentifyParams,
        inputs=(Input("data", lazy=True, doc="the data table (read slice by slice, whole episodes, in the workers)"),),
        outputs=("model", "path", "aliases"),
        version="1",
        doc="narmax.regressors and narmax.ope's TSQR fused: each worker expands a slice of whole episodes into "
        "candidates and returns only its R factor, so the candidate matrix never exists; the outputs of narmax.ope.",
    )


def _validate_spec() -> StageSpec:
    return StageSpec(
        name="narmax.validate",
        func=narmax_validate,
        params=ValidateParams,
        inputs=(
            Input("models", many=True, doc="model tables (narmax.ope); a table may hold several outputs"),
            Input("data", doc="the table to validate on: every variable the models use, an episode column; read "
                  "whole (rank correlations and MAE are over every prediction; a feature table, not scans)"),
        ),
        outputs=("metrics", "per_episode", "predictions", "residual_tests", "plot", "domain"),
        version="1",
        doc=(
            "Validate NARMAX models: one-step-ahead and free-run prediction (coupled models, reset per "
            "episode), MAE+-SE, RMSE, RRSE, R^2, Spearman, Billings' residual correlation tests, a plot."
        ),
    )


def _compare_spec() -> StageSpec:
    return StageSpec(
        name="narmax.compare",
        func=narmax_compare,
        params=CompareParams,
        inputs=(
            Input("models", many=True, gather=True, doc="model tables: every variant of a swept stage"),
            Input("metrics", many=True, optional=True, gather=True,
                  doc="narmax.validate metrics, matched to the models by their swept values"),
        ),
        outputs=("comparison",),
        version="1",
        doc="Compare models (the variants of a sweep): terms, criterion and validation metrics per output.",
    )


def _analyze_spec() -> StageSpec:
    return StageSpec(
        name="narmax.analyze",
        func=narmax_analyze,
        params=AnalyzeParams,
        inputs=(Input("models", many=True, doc="model tables (narmax.ope); a table may hold several outputs"),),
        outputs=("poles", "gains", "step", "plot"),
        version="1",
        doc="Analyse a response model around an operating point: linearised poles, time constants, damping, "
        "static gains, stability, the step response (a figure).",
    )


@hookimpl
def pipe_format_table(table):
    return format_model_table(table)


@hookimpl
def pipe_export_table(table, format):
    return export_model_table(table, format)
