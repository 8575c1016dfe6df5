"""The values that travel between narmax's layers: rules, selections, noise settings, specs (frozen).

Below every sub-package (``basis``, ``estimation``, ``simulation``, ``validation``,
``selection``, ``identification``), so that each can name what it takes and returns without
importing a layer above it. Nothing here computes: these are the typed forms of what used to
travel as ``**rules`` / ``**common`` dicts.

* :class:`Rules` -- the stopping and pruning rules of one forward selection;
* :class:`Selection` -- one output's selected terms, coefficients and what the stage reports;
* :class:`NoiseSettings`, :class:`NoiseFit` -- a NARMAX noise model asked for, and how its
  extended-least-squares iteration went;
* the strategies of :func:`plugins.narmax.identification.identify`: :class:`OneStep`,
  :class:`NoiseModel`, :class:`FreeRunSearch`, :class:`HeldOut`, :class:`HeldOutPaired`,
  :class:`Structure`; the estimators
  :class:`LeastSquaresFit` and :class:`InstrumentalFit`; and :class:`IdentSpec`, which holds
  one of each with the run's settings.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

#: The generators of candidate models of the held-out choice (``selection/choice.py``).
GENERATORS = ("one_step", "pruned", "noise", "simulation", "refined")
ALIAS_TOL = 1e-10  # relative remainder below which a candidate is a dependent alias (``selection/frols.py``)


@dataclass(frozen=True)
class Rules:
    """The stopping and pruning rules of a forward selection (``selection/criteria.py`` documents them)."""

    criterion: str = "aic"
    err_tol: float = 1e-3
    n_terms: int | None = None
    max_terms: int = 30
    prune: str = "none"
    alias_tol: float = ALIAS_TOL


DEFAULT_RULES = Rules()  #: the rules a selection follows when none are given


@dataclass(frozen=True)
class Selection:
    """One output's identified model with everything the stage reports about it."""

    output: str
    terms: list[str]
    err: np.ndarray
    coefficients: np.ndarray
    std_errors: np.ndarray
    rss: float
    sigma2: float
    n_samples: int
    criterion_value: float | None
    chosen_from: str  # "forward" or "backward"
    stop: str
    yy: float = 0.0  # the output's energy y'y
    algorithm: str = "tsqr"  # the forward pass's algorithm (see choose_algorithm)
    path: list[dict[str, Any]] = field(default_factory=list)
    aliases: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def meta(self) -> dict[str, Any]:
        return {
            "n_samples": self.n_samples,
            "n_terms": len(self.terms),
            "rss": self.rss,
            "sigma2": self.sigma2,
            "criterion_value": self.criterion_value,
            "chosen_from": self.chosen_from,
            "forward_stop": self.stop,
            "algorithm": self.algorithm,
            "unexplained": self.unexplained,
        }

    @property
    def unexplained(self) -> float:
        """1 - sum(ERR) of the final model: the fraction of y'y left in the residual."""
        return self.rss / self.yy if self.yy else 0.0


@dataclass(frozen=True)
class NoiseSettings:
    """The noise model asked for: residual lags ``1..lags``, monomials up to ``degree``."""

    lags: int
    degree: int = 1
    tol: float = 1e-4
    max_iter: int = 20

    def __post_init__(self) -> None:
        if self.lags < 1:
            raise ValueError(f"noise lags must be >= 1. Got {self.lags}")
        if self.degree < 1:
            raise ValueError(f"noise degree must be >= 1. Got {self.degree}")
        if not self.tol > 0:
            raise ValueError(f"noise tolerance must be > 0. Got {self.tol}")
        if self.max_iter < 1:
            raise ValueError(f"noise iteration cap must be >= 1. Got {self.max_iter}")


@dataclass(frozen=True)
class NoiseFit:
    """How the ELS iteration of one output went (reported in the model meta and as metrics)."""

    iterations: int
    selections: int
    change: float
    converged: bool
    n_candidates: int

    def meta(self) -> dict[str, Any]:
        return {
            "noise_iterations": self.iterations,
            "noise_selections": self.selections,
            "noise_change": self.change,
            "noise_converged": self.converged,
        }


# -- strategies: how the terms are chosen ---------------------------------------------------------
@dataclass(frozen=True)
class OneStep:
    """The stopping rule's choice on the one-step (FROLS/ERR) forward path."""

    name: Literal["one_step"] = "one_step"


@dataclass(frozen=True)
class NoiseModel:
    """NARMAX: process and noise terms selected together by extended least squares, then guarded."""

    noise: NoiseSettings
    name: Literal["noise_model"] = "noise_model"


@dataclass(frozen=True)
class FreeRunSearch:
    """The one-step choice refined by the joint free-run (simulation) error over the training episodes."""

    min_improvement: float = 0.01
    folds: int = 1
    refine: bool = False
    start: Literal["one_step", "first_term"] = "one_step"
    name: Literal["free_run"] = "free_run"


@dataclass(frozen=True)
class HeldOut:
    """The candidate model (from several generators) that simulates best on data held out from its fit.

    ``noise`` is the noise model asked for (its selections, guarded, are the noise generator's,
    and the NARX path the others'); without one, the noise generator uses ``generator_noise``.
    """

    folds: int = 3
    holdout: Literal["auto", "episodes", "blocks"] = "auto"
    generators: tuple[str, ...] = GENERATORS
    refine_structures: int = 1
    min_improvement: float = 0.01
    noise: NoiseSettings | None = None
    generator_noise: NoiseSettings = NoiseSettings(2, 1)
    name: Literal["held_out"] = "held_out"


@dataclass(frozen=True)
class HeldOutPaired:
    """The one-step choice unless a candidate simulates clearly better on repeated held-out time blocks (issue 33).

    Each candidate is compared with the one-step choice on the same folds, and kept only when it
    beats it by ``threshold`` paired standard errors (``selection/repeated_held_out.py``). None
    means the stated default rule: ``folds`` 5 (or as many as the shortest episode allows),
    ``repeats`` 2 below 5,000 training rows, ``refine`` 3 structures for a linear candidate set
    (else 1), ``generators`` all of them (without ``noise`` where ``narmax.regressors`` excludes
    variables per output). ``noise`` is the noise model asked for (its guarded selections are the
    noise generator's, and the anchor its process part); without one, the noise generator uses
    ``generator_noise``.
    """

    folds: int | None = None
    repeats: int | None = None
    threshold: float = 1.0
    refine: int | None = None
    generators: tuple[str, ...] | None = None
    min_improvement: float = 0.01
    noise: NoiseSettings | None = None
    generator_noise: NoiseSettings = NoiseSettings(2, 1)
    name: Literal["held_out_paired"] = "held_out_paired"


@dataclass(frozen=True)
class Structure:
    """The structure mode: iterative OFR restarted from each selected term, sizes by ``score`` (extended BIC).

    With ``noise``, the iOFR selection runs inside extended least squares (then guarded, as the
    noise model's).
    """

    noise: NoiseSettings | None = None
    score: Literal["ebic", "bic", "aic"] = "ebic"
    name: Literal["structure"] = "structure"


Strategy = OneStep | NoiseModel | FreeRunSearch | HeldOut | HeldOutPaired | Structure


# -- estimators: the coefficients of the chosen terms ---------------------------------------------
@dataclass(frozen=True)
class LeastSquaresFit:
    """Least squares (from the selection itself)."""

    name: Literal["ls"] = "ls"


@dataclass(frozen=True)
class InstrumentalFit:
    """Instrumental variables from the instrument columns the candidate table carries."""

    name: Literal["iv"] = "iv"


Estimator = LeastSquaresFit | InstrumentalFit


@dataclass(frozen=True)
class IdentSpec:
    """Everything :func:`~plugins.narmax.identification.identify` needs besides the data.

    ``outputs`` picks outputs of the candidate table (None: all); ``domain_points`` is the
    number of training rows a model's domain keeps (None: no domain recorded);
    ``closed_loop_threshold`` 1 disables the feedback check; ``bootstrap`` resamples per-term
    confidence (0: none).
    """

    rules: Rules = Rules()
    strategy: Strategy = OneStep()
    estimator: Estimator = LeastSquaresFit()
    outputs: tuple[str, ...] | None = None
    algorithm: Literal["auto", "tsqr", "direct"] = "auto"
    chunk_rows: int = 50_000
    bootstrap: int = 0
    domain_points: int | None = 2000
    closed_loop_threshold: float = 0.9


# -- what identification takes and gives ----------------------------------------------------------
@dataclass(frozen=True)
class CandidateTable:
    """A ``narmax.regressors`` table: its frame (eager or a lazy scan) and metadata, and what to identify.

    ``outputs`` are the outputs to identify (a subset of ``meta["outputs"]``, in order);
    ``loop`` holds fixed models that close the loop in free runs (a controller).
    """

    df: Any  # polars DataFrame or LazyFrame
    meta: Mapping[str, Any]
    outputs: tuple[str, ...]
    loop: Mapping[str, Any] | None = None

    @property
    def candidates(self) -> list[str]:
        return list(self.meta["candidates"])

    @property
    def episode(self) -> str:
        return self.meta.get("episode", "episode")


@dataclass(frozen=True)
class Chosen:
    """What a strategy gives: the selections, per-output noise fits, metadata and metrics it adds.

    ``extra`` goes into the shared metadata of the model table (in its order); ``noise`` is the
    noise model the selections carry (None: NARX models).
    """

    selections: list[Selection]
    fits: Mapping[str, NoiseFit] = field(default_factory=dict)
    extra: Mapping[str, Any] = field(default_factory=dict)
    metrics: Mapping[str, Any] = field(default_factory=dict)
    noise: NoiseSettings | None = None


@dataclass(frozen=True)
class Identified:
    """The result of :func:`~plugins.narmax.identification.identify`: selections and all that is reported of them.

    ``notes`` are warnings for the user, ``metrics`` numbers to report (both in the order they
    arose); ``conf`` per-output bootstrap confidence, ``ranges`` each output's training range,
    ``domain_frame`` the table the models' training domains are measured on (None: none).
    """

    chosen: Chosen
    extra: Mapping[str, Any]
    notes: list[str] = field(default_factory=list)
    metrics: Mapping[str, Any] = field(default_factory=dict)
    conf: Mapping[str, Mapping[str, Any]] | None = None
    ranges: Mapping[str, Any] | None = None
    domain_frame: Any = None

    @property
    def selections(self) -> list[Selection]:
        return self.chosen.selections
