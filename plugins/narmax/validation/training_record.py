"""What a model learnt from: the domain of its regressors, read off the candidate table.

It is read off the same candidate (regressor) table the structure was selected on, so it
describes exactly the rows the coefficients were fitted to:

- :func:`model_domains` records, per output, the domain of the base regressors its process terms
  read (:mod:`plugins.narmax.validation.domain`);
- the closed-loop check on the same table is :mod:`plugins.narmax.validation.feedback`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import polars as pl

from plugins.narmax.model import Model
from plugins.narmax.terms import NOISE, format_term, parse_term
from plugins.narmax.validation.domain import Domain, fit_domain

DOMAIN_KEY = "domain"  # a model's meta key holding Domain.to_meta()


def _collect(frame: pl.DataFrame | pl.LazyFrame, columns: Sequence[str]) -> pl.DataFrame:
    cols = list(dict.fromkeys(columns))
    out = frame.select(cols)
    return out.collect() if isinstance(out, pl.LazyFrame) else out


def model_variables(model: Model) -> list[str]:
    """The base regressors (``d(k-1)``, ``u3(k)``) a model's process terms read, as candidate names."""
    return [format_term([(name, lag)]) for name, lag in model.process().regressors if name != NOISE]


def model_domains(
    frame: pl.DataFrame | pl.LazyFrame, models: Sequence[Model], *, max_points: int = 2000, episode: str = "episode"
) -> dict[str, Domain]:
    """The training domain of each model's variables (outputs whose variables are not columns are left out).

    Reference distances leave one episode (the ``episode`` column, when the frame has it) out.
    """
    columns = set(frame.collect_schema().names())
    wanted = {m.output: model_variables(m) for m in models}
    wanted = {o: v for o, v in wanted.items() if v and set(v) <= columns}
    if not wanted:
        return {}
    groups = episode if episode in columns else None
    data = _collect(frame, [c for v in wanted.values() for c in v] + ([groups] if groups else []))
    labels = data[groups].to_numpy() if groups else None
    return {
        out: fit_domain(data.select(v).to_numpy().astype(np.float64), v, max_points=max_points, groups=labels)
        for out, v in wanted.items()
    }


def domain_of(model: Model) -> Domain | None:
    """The domain recorded in a model's metadata, if any."""
    meta = model.meta.get(DOMAIN_KEY)
    return Domain.from_meta(meta) if meta else None


def lagged_variables(data: pl.DataFrame, variables: Sequence[str], episode: str | None) -> np.ndarray:
    """The values of ``variables`` (candidate names such as ``d(k-1)``) on every row of ``data``.

    Lags are taken within episodes (NaN where a lag reaches before the episode's start); a
    variable whose column is missing is all NaN.
    """
    exprs = []
    for name in variables:
        (factor,) = parse_term(name)
        if factor.name not in data.columns:
            exprs.append(pl.lit(None, dtype=pl.Float64).alias(name))
            continue
        col = pl.col(factor.name).cast(pl.Float64).shift(factor.lag)
        exprs.append((col.over(episode) if episode else col).alias(name))
    return data.select(exprs).to_numpy().astype(np.float64) if exprs else np.empty((data.height, 0))


def outside_by_episode(
    data: pl.DataFrame, models: Mapping[str, Model], episode: str | None, **kw
) -> pl.DataFrame:
    """Per episode and output, the share of rows outside the model's recorded domain.

    Rows whose lags reach before the episode start, or with a missing value, are not judged.
    Outputs without a recorded domain are left out. ``kw`` goes to :meth:`Domain.outside`.
    """
    rows: list[dict] = []
    labels = data[episode].cast(pl.String).to_numpy() if episode else np.full(data.height, "all", dtype=object)
    step = pl.int_range(pl.len())
    position = data.select(step.over(episode) if episode else step).to_series().to_numpy()
    for out, model in models.items():
        dom = domain_of(model)
        if dom is None:
            continue
        x = lagged_variables(data, dom.variables, episode)
        max_lag = max(parse_term(name)[0].lag for name in dom.variables)
        # not judged: rows whose lags reach before the episode start, or with a missing value
        # (no door detected: the model cannot be evaluated there either)
        judged = (position >= max_lag) & np.isfinite(x).all(axis=1)
        flags = dom.outside(np.where(np.isfinite(x), x, 0.0), **kw)
        for label in dict.fromkeys(labels.tolist()):
            sel = (labels == label) & judged
            if sel.any():
                rows.append({"episode": str(label), "output": out, "steps": int(sel.sum()),
                             "outside_domain": float(flags[sel].mean())})
    return pl.DataFrame(rows, schema={"episode": pl.String, "output": pl.String, "steps": pl.Int64,
                                      "outside_domain": pl.Float64})


def domain_warnings(shares: pl.DataFrame, limit: float, what: str) -> list[str]:
    """One warning per output whose episodes have more than ``limit`` of their steps outside the domain."""
    out = []
    for (output,), group in shares.group_by(["output"], maintain_order=True):
        bad = group.filter(pl.col("outside_domain") > limit).sort("outside_domain", descending=True)
        if bad.height:
            names = ", ".join(f"{e} ({100 * s:.0f}%)" for e, s in bad.select("episode", "outside_domain").head(5).iter_rows())
            more = f" and {bad.height - 5} more" if bad.height > 5 else ""
            out.append(
                f"output {output!r}: {bad.height} of {group.height} {what} have more than {100 * limit:g}% of their "
                f"steps outside the model's training domain: {names}{more}; the model extrapolates there"
            )
    return out
