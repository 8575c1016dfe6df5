"""``NARX``: identify a polynomial NARX model from arrays or data frames, and predict with it.

scikit-learn's conventions: a keyword-only constructor whose arguments are stored as given,
``get_params`` / ``set_params``, ``fit`` returning ``self``, fitted values ending in ``_``. It
builds the same candidate table as ``narmax.regressors`` and identifies through the same
``identification.identify`` as ``narmax.ope``, so the same data and settings give the same
model, bit for bit (``tests/plugins/narmax/test_api.py``)::

    model = NARX(degree=2, ylag=2, xlag=2).fit(X, y)
    model.model                  # the Model: terms, coefficients, equations (format_models), export
    model.predict(X, y[:2])      # free run from the first outputs
    model.predict(X, y, steps=5) # each sample predicted by a free run started 5 steps before it

Bad input raises one ``ValueError`` (or ``TypeError``) naming the argument: wrong shapes,
NaN or infinite values, fewer rows than the lags need, non-numeric columns, unknown
parameters; never a traceback from deep inside numpy.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np
import polars as pl

from plugins.errors import InputError
from plugins.narmax.basis.regressors import CandidateSpec, build_regressors
from plugins.narmax.identification import identify
from plugins.narmax.identification.results import results
from plugins.narmax.model import Model
from plugins.narmax.sample_time import KEY as SAMPLE_TIME_KEY
from plugins.narmax.sample_time import table_sample_time
from plugins.narmax.simulation.prediction import Segments, free_run, k_step, set_max_lag
from plugins.narmax.types import (
    CandidateTable,
    Estimator,
    HeldOutPaired,
    IdentSpec,
    LeastSquaresFit,
    Rules,
    Strategy,
)

#: The constructor's arguments, in order (``get_params``).
PARAMS = ("degree", "ylag", "xlag", "rules", "strategy", "estimator", "constant")
#: The candidate table's kind, as ``narmax.regressors`` writes it.
REGRESSORS_KIND = "narmax.regressors"


def _columns(value: Any, what: str, prefix: str) -> tuple[np.ndarray, list[str]]:
    """An array-like or data frame as a float64 (rows, columns) array and column names; errors name ``what``."""
    if isinstance(value, pl.Series):
        value = value.to_frame()
    names = [str(c) for c in value.columns] if hasattr(value, "columns") else None
    try:
        arr = np.asarray(value.to_numpy() if hasattr(value, "to_numpy") else value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be numeric (an array, or a data frame of numeric columns)") from None
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"{what} must be 1-D or 2-D (samples x columns); got shape {arr.shape}")
    names = names or ([prefix] if arr.shape[1] == 1 and prefix == "y" else
                      [f"{prefix}{i + 1}" for i in range(arr.shape[1])])
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{what} has {int(bad.sum())} NaN or infinite value(s), the first at row {row}, "
                         f"column {names[col]!r}; drop or fill them first")
    return arr, names


def _lags(value: Any, what: str, least: int) -> list[int]:
    """``ylag`` / ``xlag`` as a list: an int ``n`` is lags ``1..n`` (SysIdentPy's convention), a list as given."""
    if isinstance(value, bool) or not isinstance(value, int | Sequence):
        raise ValueError(f"{what} must be an int >= 0 or a list of lags. Got {value!r}")
    if isinstance(value, int):
        if value < 0:
            raise ValueError(f"{what} must be an int >= 0 or a list of lags. Got {value!r}")
        return list(range(1, value + 1))
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= least for v in value):
        raise ValueError(f"{what} must list ints >= {least}. Got {list(value)!r}")
    return sorted(set(value))


class NARX:
    """A polynomial NARX model fitted by FROLS/ERR on arrays (see the module docstring).

    Parameters
    ----------
    degree : int, the polynomial degree of the candidate terms
    ylag, xlag : int or list of int
        Output lags (``ylag=2``: ``y(k-1), y(k-2)``) and input lags (``xlag=2``: ``x(k-1), x(k-2)``;
        a list such as ``[0, 1]`` includes ``x(k)``)
    rules : Rules, optional
        Stopping and pruning rules (default ``Rules(criterion="bic")``, ``narmax.ope``'s)
    strategy : HeldOutPaired (the default, as ``narmax.ope``'s), OneStep, NoiseModel, FreeRunSearch, HeldOut or
        Structure (``plugins.narmax.types``)
    estimator : LeastSquaresFit or InstrumentalFit
    constant : bool, include the constant term
    """

    def __init__(self, *, degree: int = 2, ylag: int | Sequence[int] = 2, xlag: int | Sequence[int] = 2,
                 rules: Rules | None = None, strategy: Strategy | None = None, estimator: Estimator | None = None,
                 constant: bool = True):
        self.degree, self.ylag, self.xlag, self.constant = degree, ylag, xlag, constant
        self.rules, self.strategy, self.estimator = rules, strategy, estimator

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The constructor's arguments (scikit-learn's contract)."""
        return {name: getattr(self, name) for name in PARAMS}

    def set_params(self, **params: Any) -> NARX:
        """Change constructor arguments; an unknown one is an error naming it."""
        for name, value in params.items():
            if name not in PARAMS:
                raise ValueError(f"NARX has no parameter {name!r}; its parameters are {', '.join(PARAMS)}")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items() if v is not None)
        return f"NARX({args})"

    def spec(self) -> IdentSpec:
        """The identification spec of these settings (what ``narmax.ope`` with the same settings builds)."""
        return IdentSpec(self.rules or Rules(criterion="bic"), self.strategy or HeldOutPaired(),
                         self.estimator or LeastSquaresFit())

    def candidate_spec(self, inputs: Sequence[str], outputs: Sequence[str]) -> CandidateSpec:
        """The candidate set of these settings over ``inputs`` and ``outputs``."""
        if isinstance(self.degree, bool) or not isinstance(self.degree, int) or self.degree < 1:
            raise ValueError(f"degree must be an int >= 1. Got {self.degree!r}")
        return CandidateSpec.build(list(inputs), list(outputs), self.degree,
                                   input_lags=_lags(self.xlag, "xlag", 0) if inputs else 0,
                                   output_lags=_lags(self.ylag, "ylag", 1), constant=bool(self.constant))

    def _frame(self, X: Any, y: Any, need: int) -> pl.DataFrame:
        """``X`` and ``y`` as one table with the fitted column names; shapes, values and length checked."""
        ya, ynames = _columns(y, "y", "y")
        if X is None:
            xa, xnames = np.zeros((ya.shape[0], 0)), []
        else:
            xa, xnames = _columns(X, "X", "x")
        if xa.shape[0] != ya.shape[0]:
            raise ValueError(f"X has {xa.shape[0]} rows and y has {ya.shape[0]}; they must have one row per sample")
        if ya.shape[0] < need:
            raise ValueError(f"y has {ya.shape[0]} rows, fewer than the {need} the lags need (the largest lag "
                             "plus one sample to fit)")
        if set(xnames) & set(ynames):
            raise ValueError(f"X and y share column name(s) {sorted(set(xnames) & set(ynames))}")
        return pl.DataFrame({**{n: xa[:, i] for i, n in enumerate(xnames)},
                             **{n: ya[:, i] for i, n in enumerate(ynames)}})

    def fit(self, X: Any, y: Any) -> NARX:
        """Identify the model of ``y`` (n,) or (n, outputs) from inputs ``X`` (n,) or (n, inputs); returns ``self``."""
        if y is None:
            raise ValueError("y is required: the outputs to model, shape (n,) or (n, outputs)")
        names = (_columns(X, "X", "x")[1] if X is not None else [], _columns(y, "y", "y")[1])
        spec = self.candidate_spec(*names)
        lag = max([*spec.input_lags, *spec.output_lags, 0])
        df = self._frame(X, y, lag + 2)
        try:
            rm = build_regressors(df, spec, source="X, y")
        except InputError as exc:
            raise ValueError(str(exc)) from None
        meta = {**spec.meta(), "kind": REGRESSORS_KIND, "candidates": rm.candidates, "episode": "episode",
                "dropped_rows": rm.n_dropped, "time": None}
        meta[SAMPLE_TIME_KEY] = table_sample_time(rm.df, "episode", None)  # as narmax.ope records it
        ident = self.spec()
        found = identify(CandidateTable(rm.df, meta, tuple(spec.outputs)), ident)
        res = results(found, meta, ident)
        for note in res.notes:
            warnings.warn(note, UserWarning, stacklevel=2)
        self.models_ = {m.output: m for m in res.models}
        self.meta_, self.inputs_, self.outputs_ = res.shared, list(spec.inputs), list(spec.outputs)
        self.max_lag_ = set_max_lag(self.models_)
        return self

    @property
    def model(self) -> Model:
        """The fitted model (of the one output; with several, see ``models_``)."""
        self._check_fitted()
        if len(self.models_) != 1:
            raise ValueError(f"this NARX models {len(self.models_)} outputs {self.outputs_}; use models_[name]")
        return next(iter(self.models_.values()))

    def _check_fitted(self) -> None:
        if not hasattr(self, "models_"):
            raise ValueError("this NARX is not fitted yet: call fit(X, y) first")

    def predict(self, X: Any, y: Any, *, steps: int | None = None) -> np.ndarray:
        """Predictions, shape (n,) for one output or (n, outputs).

        Without ``steps``, a free run: ``y`` holds at least the first ``max_lag_`` outputs (the
        initial conditions; later rows are not read). With ``steps=k``, ``y`` holds every measured
        output and each sample is predicted by a free run started ``k`` steps before it. The first
        ``max_lag_`` predictions are the given outputs.
        """
        self._check_fitted()
        if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
            raise ValueError(f"steps must be an int >= 1 (or None for a free run). Got {steps!r}")
        xa, _ = (np.zeros((0, 0)), []) if X is None else _columns(X, "X", "x")
        n = xa.shape[0] if self.inputs_ else (_columns(y, "y", "y")[0].shape[0] if steps else None)
        if xa.shape[1] != len(self.inputs_):
            raise ValueError(f"X has {xa.shape[1]} column(s); the model was fitted on {len(self.inputs_)} "
                             f"({', '.join(self.inputs_)})")
        ya = self._initial(y, n, steps)
        series = {**{c: xa[:, i] for i, c in enumerate(self.inputs_)}, **{o: ya[:, j] for j, o in
                                                                          enumerate(self.outputs_)}}
        seg = Segments.from_arrays([series])
        sim = free_run(self.models_, seg) if steps is None else k_step(self.models_, seg, steps)
        out = np.column_stack([sim[o][: ya.shape[0], 0] for o in self.outputs_])
        out[: self.max_lag_] = ya[: self.max_lag_]
        return out[:, 0] if out.shape[1] == 1 else out

    def _initial(self, y: Any, n: int | None, steps: int | None) -> np.ndarray:
        """The outputs a prediction starts from: ``n`` rows, NaN past the initial conditions of a free run."""
        if y is None:
            raise ValueError(f"y is required: the first {self.max_lag_} output(s) for a free run, or every measured "
                             "output with steps")
        ya, _ = _columns(y, "y0" if steps is None else "y", "y")
        what = "y0" if steps is None else "y"
        if ya.shape[1] != len(self.outputs_):
            raise ValueError(f"{what} has {ya.shape[1]} column(s); the model has {len(self.outputs_)} output(s)")
        if ya.shape[0] < self.max_lag_:
            raise ValueError(f"{what} must hold at least the first {self.max_lag_} output(s) (the largest lag); "
                             f"got {ya.shape[0]}")
        n = ya.shape[0] if n is None else n
        if steps is not None and ya.shape[0] != n:
            raise ValueError(f"y has {ya.shape[0]} rows and X has {n}; with steps they must have one row per sample")
        full = np.full((n, ya.shape[1]), np.nan)
        keep = ya.shape[0] if steps is not None else self.max_lag_
        full[:keep] = ya[:keep]
        return full
