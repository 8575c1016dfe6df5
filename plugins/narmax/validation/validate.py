"""Validate a model set on held-out data: predictions, metrics, residual correlation tests.

The library behind the ``narmax.validate`` stage (``stages.py`` only adapts it):

1. :func:`select_validation` picks the validation rows by episode (an explicit list,
   or a fraction of the episodes or of each episode's rows, first or last part).
2. :func:`validate` cuts the rows into gap-free segments (rows with a missing value in
   any column the models use are dropped, and their episode split there), predicts
   one step ahead and/or runs the models free from each segment's start
   (:mod:`plugins.narmax.simulation.prediction`), and computes the metrics of
   :mod:`plugins.narmax.validation.metrics` per output and mode, overall and per episode, plus
   Billings' correlation tests (:mod:`plugins.narmax.validation.residual_correlation`) of the one-step
   residuals.

Both modes predict the same samples: every sample of a segment from ``L`` on, where
``L`` is the largest lag in the model set, so their metrics compare like with like.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.estimation.extended_least_squares import one_step_noise
from plugins.narmax.model import Model
from plugins.narmax.simulation.prediction import (
    Segments,
    data_variables,
    free_run,
    k_step,
    one_step,
    segments_from_frame,
    set_max_lag,
    with_functions,
)
from plugins.narmax.terms import NOISE
from plugins.narmax.validation.metrics import metrics_frame
from plugins.narmax.validation.residual_correlation import residual_tests

Mode = Literal["one_step", "free_run", "k_step"]
MODES: tuple[Mode, ...] = ("one_step", "free_run")  # the default pair ("both")
ALL_MODES: tuple[Mode, ...] = ("one_step", "free_run", "k_step")


@dataclass(frozen=True)
class ValidationSettings:
    """What :func:`validate` predicts and measures (the table's layout aside).

    ``modes``: any of ``one_step``, ``free_run``, ``k_step`` (each sample predicted by a free run
    started ``k`` steps before it, :func:`plugins.narmax.simulation.prediction.k_step`).
    ``reference``: output -> another column to compare its predictions with as well, e.g. the
    hard-wired controller's command (the paper's "imitation" Spearman, section 3.4.1).
    ``correlation_tests``: run Billings' correlation tests, up to lag ``max_lag``, on the one-step
    residuals (which are computed for them even when ``modes`` has no ``one_step``).
    """

    modes: Sequence[Mode] = MODES
    reference: Mapping[str, str] | None = None
    correlation_tests: bool = True
    max_lag: int = 20
    k: int = 5


DEFAULT_SETTINGS = ValidationSettings()


@dataclass(frozen=True)
class ValidationResult:
    """What :func:`validate` returns.

    ``metrics`` has one row per output x mode x ``against`` (the output's own column,
    or its reference column); ``per_episode`` the same per episode; ``predictions`` one
    row per predicted sample; ``residual_tests`` one row per output x test x input.
    ``notes`` are the warnings to show the user (dropped rows, short segments, diverged
    simulations).
    """

    metrics: pl.DataFrame
    per_episode: pl.DataFrame
    predictions: pl.DataFrame
    residual_tests: pl.DataFrame
    dropped_rows: int
    segments: int
    notes: tuple[str, ...]


def select_validation(
    df: pl.DataFrame,
    episode: str | None,
    *,
    episodes: Sequence[Any] | None = None,
    fraction: float | None = None,
    part: Literal["first", "last"] = "last",
    by: Literal["episodes", "rows"] = "episodes",
    source: str = "data",
) -> pl.DataFrame:
    """The validation rows of a table.

    Parameters
    ----------
    df : polars.DataFrame
    episode : str or None
        The episode column (None: the table is one episode).
    episodes : sequence, optional
        Explicit episode ids to keep; every one must exist.
    fraction, part, by : optional
        With ``fraction`` set (and ``episodes`` not): ``by="episodes"`` keeps the
        ``part`` (first or last) ``round(fraction * n_episodes)`` episodes (at least one)
        in order of first appearance: separate validation runs. ``by="rows"`` keeps the
        first or last ``round(fraction * n)`` rows of every episode: the paper's "second
        half of one long recording".
    source : str
        Names the table in error messages.

    Returns
    -------
    polars.DataFrame
        The selected rows, in their original order. Neither option: all rows.
    """
    if episodes is not None and fraction is not None:
        raise ValueError("give either an explicit list of episodes or a fraction, not both")
    if episode is not None and episode not in df.columns:
        raise InputError(
            f"no episode column {episode!r}; columns: {', '.join(df.columns)} "
            "(set episode: null for a table that is one recording)",
            source=source,
        )
    if episodes is not None:
        return _listed_episodes(df, episode, episodes, source)
    if fraction is None:
        return df
    return _fraction_of(df, episode, fraction, part, by)


def _listed_episodes(df: pl.DataFrame, episode: str | None, episodes: Sequence[Any], source: str) -> pl.DataFrame:
    """The rows of the listed episodes; every one must exist."""
    if episode is None:
        raise ValueError("an explicit list of episodes needs an episode column")
    present = df.get_column(episode).unique(maintain_order=True).to_list()
    wanted = list(episodes)
    missing = [e for e in wanted if e not in set(present)]
    if missing:
        shown = ", ".join(map(str, present[:20])) + (" ..." if len(present) > 20 else "")
        raise InputError(
            f"validation episode(s) {', '.join(map(str, missing))} not in column {episode!r}; it has {shown}",
            source=source,
        )
    return df.filter(pl.col(episode).is_in(wanted))


def _fraction_of(
    df: pl.DataFrame, episode: str | None, fraction: float, part: Literal["first", "last"], by: Literal["episodes", "rows"]
) -> pl.DataFrame:
    """The first or last ``fraction`` of the episodes (``by="episodes"``) or of every episode's rows (``by="rows"``)."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must be in (0, 1]. Got {fraction}")
    if by == "episodes":
        if episode is None:
            raise ValueError("a split by episodes needs an episode column (or use by: rows)")
        present = df.get_column(episode).unique(maintain_order=True).to_list()
        n_keep = max(1, round(fraction * len(present)))
        keep = present[:n_keep] if part == "first" else present[len(present) - n_keep :]
        return df.filter(pl.col(episode).is_in(keep))
    if by != "rows":
        raise ValueError(f"by must be 'episodes' or 'rows'. Got {by!r}")
    group = pl.lit(0) if episode is None else pl.col(episode)
    pos = pl.int_range(pl.len()).over(group)
    n = pl.len().over(group)
    n_keep = (n.cast(pl.Float64) * fraction).round().cast(pl.Int64)
    cond = pos < n_keep if part == "first" else pos >= n - n_keep
    return df.filter(cond)


def validate(
    models: Mapping[str, Model],
    df: pl.DataFrame,
    settings: ValidationSettings = DEFAULT_SETTINGS,
    *,
    episode: str | None = "episode",
    position: str | None = None,
    source: str = "data",
) -> ValidationResult:
    """Predict with a model set on a table and measure how well it does.

    Parameters
    ----------
    models : mapping of str to Model
        Output -> model; outputs may feed each other (see :mod:`plugins.narmax.simulation.prediction`).
    df : polars.DataFrame
        Validation rows (see :func:`select_validation`), in time order per episode, with
        a column for every variable the models use.
    settings : ValidationSettings
        The modes, references, residual tests and ``k`` of k-step prediction.
    episode : str or None
        The episode column; None treats the table as one episode.
    position : str, optional
        A column with each row's step in its episode, when ``df`` is a selection of a
        longer table (see :func:`plugins.narmax.simulation.prediction.segments_from_frame`); the
        predictions' ``k`` is then the step in the original episode.
    source : str
        Names the data table in error messages.

    Returns
    -------
    ValidationResult
    """
    modes, k, max_lag, correlation_tests = settings.modes, settings.k, settings.max_lag, settings.correlation_tests
    reference = dict(settings.reference or {})
    narmax = {o: m for o, m in models.items() if m.has_noise}  # noise parts: one-step prediction only
    models = {o: m.process() for o, m in models.items()}
    _check_request(models, reference, modes)
    columns = _data_columns(models, narmax, reference, df, source)
    seg, dropped = segments_from_frame(df, columns, episode, position)
    seg = with_functions(models, seg)  # function columns from their arguments (the residual tests read them)
    lag = set_max_lag(models)
    notes = _segment_notes(seg, dropped, df.height, columns, lag)
    predicted = _predict(models, narmax, seg, lag, modes, one_step_too=correlation_tests, k=k, notes=notes)

    ep_dtype = df.schema[episode] if episode is not None else pl.Int64()
    predictions = _all_predictions(seg, lag, models, modes, predicted, reference, ep_dtype)
    metrics = _metrics(predictions, reference, ["output", "mode", "against"])
    per_episode = _metrics(predictions, reference, ["output", "mode", "against", "episode"])
    tests = (
        _residual_tests_frame(models, seg, lag, predicted["one_step"], max_lag)
        if correlation_tests
        else _residual_tests_frame({}, seg, lag, {}, max_lag)
    )
    return ValidationResult(metrics, per_episode, predictions, tests, dropped, seg.n, tuple(notes))


# --------------------------------------------------------------------------- steps of validate


def _all_predictions(seg: Segments, lag: int, models: Mapping[str, Model], modes: Sequence[Mode],
                     predicted: dict[str, dict[str, np.ndarray]], reference: Mapping[str, str],
                     ep_dtype: pl.DataType) -> pl.DataFrame:
    """Every mode's and output's predictions in one frame (a ``reference`` column only when one is asked for)."""
    frames = [
        _predictions_frame(seg, lag, out, mode, predicted[mode][out], reference.get(out), ep_dtype)
        for mode in modes
        for out in models
    ]
    predictions = pl.concat(frames) if frames else pl.DataFrame()
    if not reference:
        predictions = predictions.drop("reference")
    return predictions


def _check_request(models: Mapping[str, Model], reference: Mapping[str, str], modes: Sequence[str]) -> None:
    """References name predicted outputs; modes are known and not empty."""
    bad_ref = [o for o in reference if o not in models]
    if bad_ref:
        raise ValueError(f"reference names output(s) {', '.join(bad_ref)} that no model predicts; outputs: {', '.join(models)}")
    bad_modes = [m for m in modes if m not in ALL_MODES]
    if bad_modes or not modes:
        raise ValueError(f"modes must be a non-empty subset of {ALL_MODES}. Got {list(modes)}")


def _data_columns(models: Mapping[str, Model], narmax: Mapping[str, Model], reference: Mapping[str, str],
                  df: pl.DataFrame, source: str) -> list[str]:
    """The columns the models, references and noise parts read: present and numeric, or an InputError."""
    columns = list(dict.fromkeys([*data_variables(models), *reference.values()]))
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(
            f"missing column(s) {', '.join(missing)} that the models (or references) use; columns: {', '.join(df.columns)}",
            source=source,
        )
    non_numeric = [c for c in columns if not df.schema[c].is_numeric()]
    if non_numeric:
        raise InputError(f"column(s) {', '.join(non_numeric)} are not numeric", source=source)
    noise_reads = [v for m in narmax.values() for v, _ in m.noise().regressors if v != NOISE and v not in columns]
    absent = [v for v in noise_reads if v not in df.columns]
    if absent:
        raise InputError(f"missing column(s) {', '.join(absent)} that the noise models use", source=source)
    return [*columns, *noise_reads]  # the noise parts' process factors (u in u(k-1)*e(k-2))


def _segment_notes(seg: Segments, dropped: int, height: int, columns: Sequence[str], lag: int) -> list[str]:
    """Notes on the rows left out (missing values) and the segments too short to predict in."""
    notes: list[str] = []
    if dropped:
        notes.append(
            f"{dropped} of {height} rows have a missing value in {', '.join(columns)}: "
            "left out, and their episodes split there (each piece restarts from real data)"
        )
    short = int(np.sum(seg.lengths <= lag))
    if short:
        notes.append(f"{short} of {seg.n} segments have no more than {lag} samples (the largest lag): nothing to predict in them")
    return notes


def _predict(models: Mapping[str, Model], narmax: Mapping[str, Model], seg: Segments, lag: int,
             modes: Sequence[Mode], *, one_step_too: bool, k: int, notes: list[str]) -> dict[Mode, dict[str, np.ndarray]]:
    """Predictions per mode and output; one-step also when ``one_step_too`` (the residual tests need it).

    A free run that diverges is noted in ``notes``, per output.
    """
    predicted: dict[Mode, dict[str, np.ndarray]] = {}
    if "one_step" in modes or one_step_too:
        predicted["one_step"] = one_step(models, seg)
        for o, m in narmax.items():
            predicted["one_step"][o] = one_step_noise(m.noise(), seg.data[o], predicted["one_step"][o], seg.data, lag)
    if "free_run" in modes:
        predicted["free_run"] = free_run(models, seg)
        mask = _predicted_mask(seg, lag)
        for o, p in predicted["free_run"].items():
            count = int(np.sum(np.any(~np.isfinite(p) & mask, axis=0)))
            if count:
                notes.append(f"the free run of {o!r} diverged (inf or NaN) in {count} of {seg.n} segments")
    if "k_step" in modes:
        predicted["k_step"] = k_step(models, seg, k)
    return predicted


# --------------------------------------------------------------------------- helpers


def _predicted_mask(seg: Segments, lag: int) -> np.ndarray:
    """(T, n): True at the samples that get a prediction (from L to each segment's end)."""
    mask = seg.valid()
    mask[: min(lag, mask.shape[0])] = False
    return mask


def _predictions_frame(
    seg: Segments, lag: int, output: str, mode: str, pred: np.ndarray, ref_col: str | None, ep_dtype: pl.DataType
) -> pl.DataFrame:
    mask = _predicted_mask(seg, lag).T  # (n, T): segment-major, so samples come in time order
    seg_idx, j = np.nonzero(mask)
    episode_ids = [seg.episode[s] for s in seg_idx.tolist()]
    ref = seg.data[ref_col].T[mask] if ref_col else np.full(seg_idx.size, np.nan)
    return pl.DataFrame(
        {
            "episode": pl.Series(episode_ids, dtype=ep_dtype),
            "k": (seg.k0[seg_idx] + j).astype(np.int64),
            "output": pl.Series([output] * seg_idx.size, dtype=pl.String),
            "actual": seg.data[output].T[mask],
            "predicted": pred.T[mask],
            "mode": pl.Series([mode] * seg_idx.size, dtype=pl.String),
            "reference": ref,
        }
    )


def _metrics(predictions: pl.DataFrame, reference: Mapping[str, str], by: list[str]) -> pl.DataFrame:
    """Metrics against each output's own column, and against its reference column."""
    own = predictions.with_columns(pl.col("output").alias("against"))
    parts = [metrics_frame(own, by)]
    if reference:
        ref = (
            predictions.filter(pl.col("output").is_in(list(reference)))
            .with_columns(
                pl.col("output").replace_strict(reference, return_dtype=pl.String).alias("against"),
                pl.col("reference").alias("actual"),
            )
        )
        parts.append(metrics_frame(ref, by))
    return pl.concat(parts)


_TEST_SCHEMA = {
    "output": pl.String,
    "test": pl.String,
    "input": pl.String,
    "n": pl.Int64,
    "band": pl.Float64,
    "n_lags": pl.Int64,
    "n_outside": pl.Int64,
    "max_abs": pl.Float64,
    "lag_at_max": pl.Int64,
    "p_count": pl.Float64,
    "p_max": pl.Float64,
    "passed": pl.Boolean,
    "lags": pl.List(pl.Int64),
    "values": pl.List(pl.Float64),
}


def _residual_tests_frame(
    models: Mapping[str, Model], seg: Segments, lag: int, one_step_pred: Mapping[str, np.ndarray], max_lag: int
) -> pl.DataFrame:
    rows: list[dict] = []
    for out, m in models.items():
        seg_ranges = [(s, lag, int(seg.lengths[s])) for s in range(seg.n) if seg.lengths[s] > lag]
        resid = [seg.data[out][a:b, s] - one_step_pred[out][a:b, s] for s, a, b in seg_ranges]
        inputs = [v for v in dict.fromkeys(name for name, _ in m.regressors) if v != out]
        u = {v: [seg.data[v][a:b, s] for s, a, b in seg_ranges] for v in inputs}
        for r in residual_tests(resid, u, max_lag=max_lag):
            rows.append(
                {
                    "output": out,
                    "test": r.test,
                    "input": r.input,
                    "n": r.n,
                    "band": r.band,
                    "n_lags": r.n_lags,
                    "n_outside": r.n_outside,
                    "max_abs": r.max_abs,
                    "lag_at_max": r.lag_at_max,
                    "p_count": r.p_count,
                    "p_max": r.p_max,
                    "passed": r.passed,
                    "lags": r.lags.tolist(),
                    "values": [None if not math.isfinite(x) else float(x) for x in r.values],
                }
            )
    return pl.DataFrame(rows, schema=_TEST_SCHEMA) if rows else pl.DataFrame(schema=_TEST_SCHEMA)
