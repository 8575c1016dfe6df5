"""Sympy expressions compiled to python-flint ``arb`` ball arithmetic, for sound bounds.

Every rational constant becomes an ``arb`` ball that contains it (so 1/10 is
not silently the double 0.1); floats are exact doubles already. The result of
a compiled function on ball arguments is a ball guaranteed to contain every
value the expression takes on those arguments.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flint
import sympy as sp

_FUNCS = {
    "sin": lambda x: x.sin(),
    "cos": lambda x: x.cos(),
    "tan": lambda x: x.tan(),
    "exp": lambda x: x.exp(),
    "log": lambda x: x.log(),
    "sqrt": lambda x: x.sqrt(),
    "atan": lambda x: x.atan(),
    "Abs": abs,
    "pi": flint.arb.pi(),
}


def compile_arb(exprs: Sequence[sp.Expr], args: Sequence[sp.Symbol]) -> Callable[..., list[flint.arb]]:
    """Compile ``exprs`` to a function of ``args`` (arb balls) returning a list of arb balls."""
    consts: dict[sp.Rational, sp.Symbol] = {}

    def swap(e: sp.Expr) -> sp.Expr:
        rats = {r for r in e.atoms(sp.Rational) if not r.is_Integer}
        for r in rats:
            consts.setdefault(r, sp.Symbol(f"_q{len(consts)}"))
        return e.xreplace({r: consts[r] for r in rats}) if rats else e

    swapped = [swap(sp.sympify(e)) for e in exprs]
    qsyms = list(consts.values())
    qvals = [flint.arb(int(r.p)) / int(r.q) for r in consts]
    fn = sp.lambdify([*args, *qsyms], swapped, modules=[_FUNCS], cse=True)

    def call(*xs: flint.arb) -> list[flint.arb]:
        out = fn(*xs, *qvals)
        return [v if isinstance(v, flint.arb) else flint.arb(v) for v in out]

    return call
