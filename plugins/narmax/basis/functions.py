"""Candidate functions: new variables defined by formulas over a table's columns.

``narmax.regressors`` accepts ``functions: {s: "v*sin(alpha)/d", inv_d: "1/d"}``. Each
formula is parsed by :mod:`plugins.expressions` (a closed grammar, never ``eval``) and
evaluated with numpy over whole columns; the new variable is then lagged and multiplied
like any input, so a model may hold terms such as ``s(k-1)`` or ``inv_d(k-1)*d(k-1)^2``
(rational and trigonometric NARX models).

A function is evaluated *at the same step* as its arguments: ``s(k-1)`` is
``v(k-1)*sin(alpha(k-1))/d(k-1)``. The model table's metadata carries the formulas
(``functions``), and everything that evaluates a model on simulated values recomputes
the function columns from the simulated variables at each step through this module:

- :meth:`CandidateFunctions.columns` - whole columns (regressor matrices, one-step
  prediction, the warm-up of a free run);
- :meth:`CandidateFunctions.source` - Python source of one formula for the compiled
  free run of :mod:`plugins.narmax.simulation.prediction` (built from the parsed tree);
- :meth:`CandidateFunctions.fill` - the ``(name, lag)`` values a model reads, from
  the lagged values of the arguments (a closed-loop controller stepping scan by scan).

Functions read table columns only, not other functions.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from plugins.expressions import FUNCTIONS, Expr, parse

META_KEY = "functions"
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class CandidateFunctions:
    """An ordered set of named formulas (``name -> Expr``)."""

    exprs: Mapping[str, Expr]

    @classmethod
    def parse(cls, mapping: Mapping[str, str] | None) -> CandidateFunctions:
        """Parse ``{name: formula}``; ``ValueError`` names the function and the column of the problem."""
        exprs: dict[str, Expr] = {}
        for name, text in (mapping or {}).items():
            if not isinstance(name, str) or not _IDENTIFIER.match(name) or name == "k":
                raise ValueError(f"function name {name!r} must be an identifier (letters, digits, _) other than 'k'")
            if name in FUNCTIONS or name == "pi":
                raise ValueError(f"function name {name!r} is a built-in function or constant of the formulas")
            try:
                exprs[name] = parse(text)
            except ValueError as exc:
                raise ValueError(f"function {name!r}: {exc}") from None
            if not exprs[name].names:
                raise ValueError(f"function {name!r} reads no column: {text!r} is a constant, which the "
                                 "constant term '1' already is")
        self = cls(exprs)
        for name, e in exprs.items():
            nested = sorted(e.names & set(exprs))
            if nested:
                raise ValueError(f"function {name!r} reads the function(s) {', '.join(nested)}; "
                                 "functions may read table columns only")
        return self

    @classmethod
    def from_models(cls, models: Iterable[Any]) -> CandidateFunctions:
        """The functions a model set uses (each model's ``meta["functions"]``); they must agree."""
        texts: dict[str, str] = {}
        for m in models:
            for name, text in (getattr(m, "meta", {}) or {}).get(META_KEY, {}).items():
                if texts.setdefault(name, text) != text:
                    raise ValueError(f"function {name!r} is defined twice: {texts[name]!r} and {text!r}")
        used = {name for m in models for name, _ in m.regressors}
        return cls.parse({n: t for n, t in texts.items() if n in used})

    # ------------------------------------------------------------------ structure

    def __bool__(self) -> bool:
        return bool(self.exprs)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.exprs)

    @property
    def texts(self) -> dict[str, str]:
        """``name -> formula``: what a model table's metadata stores."""
        return {n: e.text for n, e in self.exprs.items()}

    @property
    def arguments(self) -> list[str]:
        """Every column the formulas read, in order of first use (sorted within a formula)."""
        return list(dict.fromkeys(a for e in self.exprs.values() for a in sorted(e.names)))

    def reads(self, name: str) -> frozenset[str]:
        return self.exprs[name].names

    def depending_on(self, variables: Iterable[str]) -> list[str]:
        """The functions that read any of ``variables`` (e.g. a model set's outputs)."""
        vs = set(variables)
        return [n for n, e in self.exprs.items() if e.names & vs]

    # ------------------------------------------------------------------ evaluation

    def columns(self, env: Mapping[str, Any], names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """Evaluate functions element-wise over the arrays of ``env`` (column -> array)."""
        out: dict[str, np.ndarray] = {}
        for n in self.names if names is None else names:
            value = self.exprs[n].evaluate(env)
            shape = np.broadcast_shapes(*(np.shape(env[a]) for a in self.exprs[n].names)) if self.exprs[n].names else ()
            out[n] = np.broadcast_to(np.asarray(value, dtype=np.float64), shape).copy()
        return out

    def fill(self, values: dict[tuple[str, int], Any], needed: Iterable[tuple[str, int]]) -> dict[tuple[str, int], Any]:
        """Add ``values[(f, lag)]`` for each function regressor in ``needed``, from its arguments at that lag."""
        for name, lag in needed:
            if name in self.exprs and (name, lag) not in values:
                e = self.exprs[name]
                values[(name, lag)] = float(e.evaluate({a: values[(a, lag)] for a in e.names}))
        return values

    def source(self, name: str, ref: Callable[[str], str]) -> tuple[str, dict[str, Any]]:
        """Python source of one formula, names replaced by ``ref(name)``, and the scope it needs.

        Built node by node from the parsed tree (numbers as float reprs, whitelisted
        numpy functions), never from the formula's text. Division and powers go through
        numpy so that a diverging simulation gives inf or NaN instead of raising.
        """
        e = self.exprs[name]
        scope: dict[str, Any] = {"_divide": np.divide, "_power": np.power}
        return _node_source(e.tree, ref, e.functions, scope), scope


def _node_source(node: tuple, ref: Callable[[str], str], functions: Mapping[str, Any], scope: dict[str, Any]) -> str:
    kind = node[0]
    if kind == "num":
        return repr(float(node[1]))
    if kind == "name":
        return ref(node[1])
    if kind == "neg":
        return f"(-{_node_source(node[1], ref, functions, scope)})"
    if kind == "call":
        fn = f"_fn_{node[1]}"
        scope[fn] = functions[node[1]].numpy
        args = ", ".join(_node_source(a, ref, functions, scope) for a in node[2])
        return f"{fn}({args})"
    left = _node_source(node[1], ref, functions, scope)
    right = _node_source(node[2], ref, functions, scope)
    if kind in ("+", "-", "*"):
        return f"({left} {kind} {right})"
    if kind == "/":
        return f"_divide({left}, {right})"
    if kind == "^":
        return f"_power({left}, {right})"
    raise ValueError(f"unknown expression node {kind!r}")
