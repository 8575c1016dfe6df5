"""Identified models as files: a Python module, JSON, LaTeX equations, a C header.

Every export is generated from the parsed terms and the exact coefficients
(``repr`` of the float64, so a value read back is bit-identical), and is
self-contained: the Python module and the C header need no import or library.

Variables are named as in :func:`plugins.narmax.model.symbol_name`: ``d(k)``
is ``d`` and ``d(k-1)`` is ``d_1``. The Python module has one function per
output taking these as keyword arguments (floats or numpy arrays) and a
``step`` function for free runs; the C header has one ``static inline``
function per output, arguments in the order its comment lists.

Every export states the sample time (the step ``k`` counts in, ``sample_time`` in the model
table's metadata, see :mod:`plugins.narmax.sample_time`): ``SAMPLE_TIME`` in the Python module,
``sample_time`` in the JSON, a comment in the LaTeX, ``NARMAX_SAMPLE_TIME`` in the C header
(``None``/``null``/unknown when the training data had no time column).

The exports take the process model only: a model table from a NARMAX fit
with noise terms marks them ``kind == "noise"``, and the caller filters them
out (``narmax.stages.export_model_table`` does), since noise terms need the
unobservable residuals and are not part of the controller.
"""

from __future__ import annotations

import json
import keyword
import math
import re
from collections.abc import Callable, Mapping
from typing import Any

from plugins.narmax.model import Model, symbol_name
from plugins.narmax.sample_time import KEY as SAMPLE_TIME_KEY
from plugins.narmax.sample_time import describe
from plugins.narmax.terms import Factor

FORMATS = ("python", "json", "latex", "c")
_C_KEYWORDS = frozenset((
    "auto", "break", "case", "char", "const", "continue", "default", "do", "double", "else", "enum", "extern",
    "float", "for", "goto", "if", "inline", "int", "long", "register", "restrict", "return", "short", "signed",
    "sizeof", "static", "struct", "switch", "typedef", "union", "unsigned", "void", "volatile", "while",
))  # fmt: skip
#: Names an argument of the Python module cannot have: keywords, and ``history``, the first
#: parameter of ``step(history, **now)`` (a variable of that name could not be passed in ``now``).
_PYTHON_RESERVED = frozenset({*keyword.kwlist, "history"})


def _identifier(name: str, reserved: frozenset[str] | set[str] = frozenset()) -> str:
    ident = re.sub(r"\W", "_", name)
    if not ident or ident[0].isdigit():
        ident = f"_{ident}"
    if keyword.iskeyword(ident) or ident in reserved:
        ident += "_"
    return ident


def _number(c: float) -> str:
    if not math.isfinite(c):
        raise ValueError(f"cannot export a non-finite coefficient ({c!r})")
    return repr(float(c))


def _product(term: tuple[Factor, ...], var: Callable[[Factor], str], power: Callable[[str, int], str]) -> list[str]:
    return [var(f) if f.power == 1 else power(var(f), f.power) for f in term]


def _sum(model: Model, var: Callable[[Factor], str], power: Callable[[str, int], str]) -> str:
    parts = []
    for term, c in zip(model.factors, model.coefficients, strict=True):
        parts.append("(" + "*".join([_number(c), *_product(term, var, power)]) + ")")
    return " + ".join(parts) if parts else "0.0"


def _args(model: Model) -> list[str]:
    return [symbol_name(name, lag) for name, lag in model.regressors]


def _check_names(models: Mapping[str, Model], functions: Mapping[str, str], reserved: frozenset[str] | set[str],
                 language: str) -> None:
    """Refuse code whose names collide: two variables as one argument, two outputs as one function.

    ``u(k-1)`` is the argument ``u_1``, and so is ``u_1(k)`` of a column named ``u_1``: such a model
    cannot be written with the documented names (``def y(*, u_1, u_1)`` does not compile). An
    argument that is a keyword of the language (a column ``lambda`` or ``double``) is refused too.
    Raises ``ValueError`` naming the variables and the column to rename.
    """
    seen: dict[str, tuple[str, int]] = {}
    for m in models.values():
        for name, lag in m.regressors:
            ident = symbol_name(name, lag)
            if ident in reserved:
                raise ValueError(f"the variable {Factor(name, lag).format()} would be the argument {ident!r}, "
                                 f"a reserved word in {language}: rename the column {name!r}")
            other = seen.setdefault(ident, (name, lag))
            if other != (name, lag):
                column = name if lag == 0 else other[0]
                raise ValueError(f"the variables {Factor(*other).format()} and {Factor(name, lag).format()} would "
                                 f"both be the argument {ident!r} in {language} (name_j stands for name(k-j)): "
                                 f"rename the column {column!r}")
    by_function: dict[str, str] = {}
    for out, fn in functions.items():
        other_out = by_function.setdefault(fn, out)
        if other_out != out:
            raise ValueError(f"the outputs {other_out!r} and {out!r} would both be the function {fn!r} in "
                             f"{language}: rename one of the columns")


def evaluation_order(models: Mapping[str, Model]) -> list[str]:
    """Outputs in an order where each one's same-step inputs (other outputs at lag 0) come first.

    Raises ``ValueError`` when outputs depend on each other at the same step
    (no free run can compute them).
    """
    order: list[str] = []
    pending = dict(models)
    while pending:
        ready = [o for o, m in pending.items()
                 if all(not (lag == 0 and name in pending and name != o) for name, lag in m.regressors)]
        if not ready:
            raise ValueError(f"outputs {', '.join(pending)} depend on each other at the same step")
        for o in ready:
            order.append(o)
            del pending[o]
    return order


# ---------------------------------------------------------------------------------------- Python


def to_python(models: Mapping[str, Model], title: str = "", sample_time: float | None = None) -> str:
    """A Python module: ``OUTPUTS``, ``LAGS``, ``SAMPLE_TIME``, one function per output and ``step``."""
    names = {o: _identifier(o, {"step", "OUTPUTS", "LAGS", "SAMPLE_TIME"}) for o in models}
    _check_names(models, names, _PYTHON_RESERVED, "Python")
    lags: dict[str, int] = {}
    for m in models.values():
        for name, lag in m.regressors:
            lags[name] = max(lags.get(name, 0), lag)
    lines = ['"""' + (title or "NARMAX models") + " exported by narmax-pipe.", ""]
    lines += [f"    {m.equation(precision=6, index='k')}" for m in models.values()]
    lines += ["", f"Sample time (one step of k): {describe(sample_time)}.",
              "Arguments: ``name`` is name(k), ``name_j`` is name(k-j); floats or numpy arrays.", '"""', ""]
    lines.append(f"OUTPUTS = {tuple(models)!r}")
    lines.append(f"SAMPLE_TIME = {sample_time!r}  # seconds per step of k (None: unknown)")
    lines.append(f"LAGS = {lags!r}  # the deepest lag each variable is used at")
    for out, m in models.items():
        args = _args(m)
        signature = f"*, {', '.join(args)}" if args else ""
        body = _sum(m, lambda f: symbol_name(f.name, f.lag), lambda x, p: f"{x}**{p}")
        lines += ["", "", f"def {names[out]}({signature}):", f'    """{m.equation(precision=6, index="k")}"""',
                  f"    return {body}"]
    lines += ["", "", _python_step(models, names)]
    return "\n".join(lines) + "\n"


def _python_step(models: Mapping[str, Model], names: Mapping[str, str]) -> str:
    order = evaluation_order(models)
    lines = [
        "def step(history, **now):",
        '    """One step of a free run at time k: the outputs at k.',
        "",
        "    history[name] holds name's past values newest first (history[name][j - 1] is",
        "    name(k-j)) for every variable used at a lag; now holds the variables used at",
        "    time k that are not outputs. Append the returned outputs to history for k+1.",
        '    """',
        "    env = dict(now)",
        "    for name, depth in LAGS.items():",
        "        for j in range(1, depth + 1):",
        "            env[f'{name}_{j}'] = history[name][j - 1]",
        "    out = {}",
    ]
    for o in order:
        call = ", ".join(f"{a}=env[{a!r}]" for a in _args(models[o]))
        lines.append(f"    out[{o!r}] = env[{o!r}] = {names[o]}({call})")
    lines.append("    return out")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------ JSON


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def to_json(models: Mapping[str, Model], meta: Mapping[str, Any] | None = None) -> str:
    """Terms with coefficients, standard errors, ERRs and factors (name, lag, power); lags; metadata."""
    meta = dict(meta or {})
    doc: dict[str, Any] = {"format": "narmax-pipe model", "version": 1, "sample_time": meta.get(SAMPLE_TIME_KEY),
                           "meta": meta, "outputs": {}}
    for out, m in models.items():
        terms = []
        for i, (term, factors) in enumerate(zip(m.terms, m.factors, strict=True)):
            terms.append({
                "term": term,
                "coefficient": float(m.coefficients[i]),
                "std_error": None if m.std_errors is None else _finite(m.std_errors[i]),
                "err": None if m.errs is None else _finite(m.errs[i]),
                "factors": [{"name": f.name, "lag": f.lag, "power": f.power} for f in factors],
            })
        doc["outputs"][out] = {
            "equation": m.equation(precision=6, index="k"),
            "terms": terms,
            "regressors": [{"name": n, "lag": lag} for n, lag in m.regressors],
            "max_lag": m.max_lag,
            "meta": dict(m.meta),
        }
    return json.dumps(doc, indent=1, default=str, allow_nan=False) + "\n"


# ----------------------------------------------------------------------------------------- LaTeX


def to_latex(models: Mapping[str, Model], precision: int = 4, sample_time: float | None = None) -> str:
    """An ``align`` environment, one equation per output (needs amsmath), after a comment with the sample time."""
    rows = [m.to_latex(precision=precision, index="k").replace(" = ", " &= ", 1) for m in models.values()]
    head = f"% sample time (one step of k): {describe(sample_time)}\n"
    return head + "\\begin{align}\n" + " \\\\\n".join(f"  {r}" for r in rows) + "\n\\end{align}\n"


# --------------------------------------------------------------------------------------------- C


def to_c(models: Mapping[str, Model], guard: str = "NARMAX_MODELS_H", sample_time: float | None = None) -> str:
    """A C99 header: ``NARMAX_SAMPLE_TIME`` and one ``static inline double NAME(...)`` per output."""
    lines = ["/* NARMAX models exported by narmax-pipe.", " *"]
    lines += [f" *   {m.equation(precision=6, index='k')}" for m in models.values()]
    lines += [" *", f" * Sample time (one step of k): {describe(sample_time)}.",
              " * Arguments: name is name(k), name_j is name(k-j). */",
              f"#ifndef {guard}", f"#define {guard}", ""]
    if sample_time is not None:
        lines += [f"#define NARMAX_SAMPLE_TIME {_number(sample_time)} /* seconds per step of k */", ""]
    macros = {guard, "NARMAX_SAMPLE_TIME"}  # a variable of either name would be replaced by the macro
    functions = {o: _identifier(o, _C_KEYWORDS | macros) for o in models}
    _check_names(models, functions, _C_KEYWORDS | macros, "C")
    for out, m in models.items():
        args = _args(m)
        params = ", ".join(f"double {a}" for a in args) or "void"
        body = _sum(m, lambda f: symbol_name(f.name, f.lag), lambda x, p: "*".join([x] * p))
        lines += [f"/* {m.equation(precision=6, index='k')} */",
                  f"static inline double {functions[out]}({params})", "{",
                  f"    return {body};", "}", ""]
    lines.append(f"#endif /* {guard} */")
    return "\n".join(lines) + "\n"


def export(models: Mapping[str, Model], format: str, meta: Mapping[str, Any] | None = None) -> str:
    """The models in one of :data:`FORMATS`; ``ValueError`` for another."""
    dt = (meta or {}).get(SAMPLE_TIME_KEY)
    if format == "python":
        return to_python(models, sample_time=dt)
    if format == "json":
        return to_json(models, meta)
    if format == "latex":
        return to_latex(models, sample_time=dt)
    if format == "c":
        return to_c(models, sample_time=dt)
    raise ValueError(f"unknown export format {format!r}; known: {', '.join(FORMATS)}")
