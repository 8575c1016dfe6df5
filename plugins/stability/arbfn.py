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


def _ipow(x: flint.arb, n: int) -> flint.arb:
    """x**n for an integer n, tight and defined for balls containing 0.

    (``arb ** int`` of a ball containing zero is nan in python-flint 0.9.)
    """
    n = int(n)
    if n == 0:
        return flint.arb(1)
    if n < 0:
        return 1 / _ipow(x, -n)
    if n == 1:
        return x
    lo, hi = x.lower(), x.upper()
    if n % 2 == 0:
        big = max(abs(lo), abs(hi), key=lambda b: b.upper()).upper()
        small = flint.arb(0) if (lo <= 0 and hi >= 0) or x.contains(0) else min(abs(lo), abs(hi), key=lambda b: b.upper()).lower()
        return _mono(small, n).union(_mono(big, n))
    return _odd(lo, n).union(_odd(hi, n))


def _mono(b: flint.arb, n: int) -> flint.arb:
    """b**n for b >= 0 by repeated multiplication (exact point balls stay sound)."""
    r = flint.arb(1)
    for _ in range(n):
        r = r * b
    return r


def _odd(b: flint.arb, n: int) -> flint.arb:
    return _mono(b, n) if b >= 0 else -_mono(-b, n) if b <= 0 else _mono(abs(b), n).union(-_mono(abs(b), n))


_FUNCS = {
    "IPOW": _ipow,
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

    ipow = sp.Function("IPOW")

    def int_powers(e: sp.Expr) -> sp.Expr:
        return e.replace(lambda z: z.is_Pow and z.exp.is_Integer, lambda z: ipow(z.base, z.exp))

    swapped = [int_powers(swap(sp.sympify(e, strict=True))) for e in exprs]  # strict: never parses a string
    qsyms = list(consts.values())
    qvals = [flint.arb(int(r.p)) / int(r.q) for r in consts]
    fn = sp.lambdify([*args, *qsyms], swapped, modules=[_FUNCS], cse=True)

    def call(*xs: flint.arb) -> list[flint.arb]:
        out = fn(*xs, *qvals)
        return [v if isinstance(v, flint.arb) else flint.arb(v) for v in out]

    return call
