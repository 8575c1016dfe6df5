"""Sympy expressions compiled to numpy interval arithmetic over arrays of boxes, outward rounded.

:func:`compile_intervals` turns a list of expressions into a function of
interval arguments ``(lo, hi)`` (arrays of one shape, one entry per box)
returning an enclosure ``(lo, hi)`` of each expression on every box at once:
the natural interval extension, evaluated with numpy, thousands of boxes per
call. It is the fast path of :mod:`plugins.stability.certify`; the exact
ball arithmetic of :mod:`plugins.stability.arbfn` stays the reference and
confirms every counterexample.

What is rigorous:

- ``+ - *``, division and ``sqrt`` are IEEE-754 operations, correctly rounded,
  so one step outward after each makes every result enclose the exact one. The
  step is ``x -/+ (|x| 2^-52 + 2^-1074)``: for a normal x, ``|x| 2^-52`` (exact)
  is at least ulp(x), and the smallest subnormal 2^-1074 covers zeros,
  subnormals and the rounding of ``|x| 2^-52`` near underflow; since x +/- ulp(x)
  is a double and rounding is monotone, the result is at least one double
  beyond x, as ``np.nextafter`` (which is 8 times slower on arrays) would give,
  sometimes two. An infinite bound that would step the wrong way (+inf - inf)
  gives NaN, which becomes the whole line. Integer powers are repeated multiplications, each rounded
  outward, with the tight even-power rule (``[-1, 2]^2 = [0, 4]``).
- Rational constants are enclosed by the neighbouring doubles (1/10 is not
  the double 0.1); Floats are the exact doubles the expression holds; ``pi``
  lies between its two neighbouring doubles.
- ``sin``, ``cos``, ``exp``, ``log``, ``atan`` and ``tan`` come from the
  platform's libm, which IEEE does not require to round correctly. glibc
  documents errors of at most 1-2 ulp for them on x86-64; each result is
  widened by 8 ulp outward (and clamped to [-1, 1] for sin and cos), so the
  enclosure holds whenever libm is within that documented error. Extrema of
  sin and cos inside an interval are included with a margin.
- Anything not finite (a division by an interval holding 0, a power of a
  negative base) becomes the whole line, which certifies nothing.

Expressions with other functions raise :class:`Unsupported` at compile time;
callers then use the ball-arithmetic path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

Interval = tuple[np.ndarray, np.ndarray]
IntervalFn = Callable[..., list[Interval]]

_INF = np.inf
_LIBM_ULPS = 8  # outward widening of libm results, beyond glibc's documented 1-2 ulp


class Unsupported(ValueError):
    """The expression uses an operation this module does not enclose."""


_ULP = 2.0**-52  # |x| * 2^-52 >= ulp(x) for every normal double x
_TINY = 5e-324  # 2^-1074, the smallest subnormal


def _down(x: np.ndarray) -> np.ndarray:
    """A double at least one below x (see the module docstring: the outward step)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return x - (np.abs(x) * _ULP + _TINY)


def _up(x: np.ndarray) -> np.ndarray:
    """A double at least one above x."""
    with np.errstate(invalid="ignore", over="ignore"):
        return x + (np.abs(x) * _ULP + _TINY)


def _clean(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """NaN anywhere makes the whole line (certifies nothing)."""
    bad = np.isnan(lo) | np.isnan(hi)
    if bad.any():
        lo = np.where(bad, -_INF, lo)
        hi = np.where(bad, _INF, hi)
    return lo, hi


def _add(a: Interval, b: Interval) -> Interval:
    # NaN (inf - inf) propagates through every operation here and becomes the whole line at the end
    return _down(a[0] + b[0]), _up(a[1] + b[1])


def _mul(a: Interval, b: Interval) -> Interval:
    if b[0] is b[1]:
        a, b = b, a
    if a[0] is a[1]:  # a point (a parameter, a coefficient; see point()): two products
        p1, p2 = b[0] * a[0], b[1] * a[0]
        return _down(np.minimum(p1, p2)), _up(np.maximum(p1, p2))
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
    hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    return _down(lo), _up(hi)


def _recip(a: Interval) -> Interval:
    lo, hi = a
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        rlo, rhi = _down(1.0 / hi), _up(1.0 / lo)
    zero = ~((lo > 0) | (hi < 0))  # also NaN
    return np.where(zero, -_INF, rlo), np.where(zero, _INF, rhi)


def _mono_pow(x: np.ndarray, n: int, up: bool) -> np.ndarray:
    """x^n for x >= 0 by repeated multiplication, each step rounded up (or down)."""
    step = _up if up else _down
    out = x
    with np.errstate(over="ignore"):
        for _ in range(n - 1):
            out = np.maximum(step(out * x), 0.0)
    return out


def _ipow(a: Interval, n: int) -> Interval:
    if n == 0:
        return np.ones_like(a[0]), np.ones_like(a[0])
    if n < 0:
        return _recip(_ipow(a, -n))
    if n == 1:
        return a
    lo, hi = a
    if n % 2 == 0:
        mag_hi = np.maximum(np.abs(lo), np.abs(hi))
        mag_lo = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
        return _mono_pow(mag_lo, n, up=False), _mono_pow(mag_hi, n, up=True)
    # odd: monotone increasing, x^n = sign(x) |x|^n
    low = np.where(lo >= 0, _mono_pow(np.abs(lo), n, up=False), -_mono_pow(np.abs(lo), n, up=True))
    high = np.where(hi >= 0, _mono_pow(np.abs(hi), n, up=True), -_mono_pow(np.abs(hi), n, up=False))
    return low, high


def _sqrt(a: Interval) -> Interval:
    with np.errstate(invalid="ignore"):
        lo = np.where(a[0] < 0, np.nan, np.maximum(_down(np.sqrt(np.maximum(a[0], 0.0))), 0.0))
        hi = _up(np.sqrt(a[1]))
    return lo, hi


def _widen(lo: np.ndarray, hi: np.ndarray) -> Interval:
    """Outward by _LIBM_ULPS ulp, for results of libm functions."""
    with np.errstate(invalid="ignore", over="ignore"):
        lo = lo - _LIBM_ULPS * np.spacing(np.abs(lo)) - 5e-324
        hi = hi + _LIBM_ULPS * np.spacing(np.abs(hi)) + 5e-324
    return lo, hi


_TWO_PI = 2 * np.pi


def _contains_angle(lo: np.ndarray, hi: np.ndarray, phase: float) -> np.ndarray:
    """Whether [lo, hi] may contain phase + 2 pi k for some integer k (with a margin, so never missed)."""
    k = np.ceil((lo - phase) / _TWO_PI - 1e-9)
    return phase + k * _TWO_PI <= hi + 1e-9 * np.maximum(1.0, np.abs(hi))


def _trig(fn: Callable[[np.ndarray], np.ndarray], a: Interval, top: float, bottom: float) -> Interval:
    """fn = sin or cos on intervals: endpoints, and 1 / -1 where a maximum (top) or minimum may lie inside."""
    lo, hi = a
    with np.errstate(invalid="ignore"):
        f0, f1 = fn(lo), fn(hi)
    out_lo, out_hi = _widen(np.minimum(f0, f1), np.maximum(f0, f1))
    wide = ~((hi - lo) < _TWO_PI)  # also NaN and infinite widths
    out_hi = np.where(wide | _contains_angle(lo, hi, top), 1.0, np.minimum(out_hi, 1.0))
    out_lo = np.where(wide | _contains_angle(lo, hi, bottom), -1.0, np.maximum(out_lo, -1.0))
    return out_lo, out_hi


def _monotone(fn: Callable[[np.ndarray], np.ndarray]) -> Callable[[Interval], Interval]:
    def apply(a: Interval) -> Interval:
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            return _widen(fn(a[0]), fn(a[1]))

    return apply


def _log(a: Interval) -> Interval:
    with np.errstate(invalid="ignore", divide="ignore"):
        lo, hi = _widen(np.log(a[0]), np.log(a[1]))
    return np.where(a[0] <= 0, np.nan, lo), hi


def _tan(a: Interval) -> Interval:
    lo, hi = a
    pole = ((hi - lo) >= np.pi) | _contains_angle(lo, hi, np.pi / 2) | _contains_angle(lo, hi, -np.pi / 2)
    with np.errstate(invalid="ignore"):
        tlo, thi = _widen(np.tan(lo), np.tan(hi))
    return np.where(pole, -_INF, tlo), np.where(pole, _INF, thi)


def _abs(a: Interval) -> Interval:
    lo, hi = a
    mag_hi = np.maximum(np.abs(lo), np.abs(hi))
    mag_lo = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(np.abs(lo), np.abs(hi)))
    return mag_lo, mag_hi


_FUNCTIONS: dict[type, Callable[[Interval], Interval]] = {
    sp.sin: lambda a: _trig(np.sin, a, np.pi / 2, -np.pi / 2),
    sp.cos: lambda a: _trig(np.cos, a, 0.0, np.pi),
    sp.exp: _monotone(np.exp),
    sp.log: _log,
    sp.atan: _monotone(np.arctan),
    sp.tan: _tan,
    sp.Abs: _abs,
}


def _constant(value: sp.Expr) -> tuple[float, float]:
    """The tightest double interval around a sympy number."""
    if value is sp.pi:
        return float(np.nextafter(np.pi, -_INF)), float(np.nextafter(np.pi, _INF))
    if isinstance(value, sp.Float):
        x = float(value)
        return x, x
    if isinstance(value, sp.Rational):
        exact = Fraction(int(value.p), int(value.q))
        x = float(exact)
        if Fraction(x) == exact:
            return x, x
        return (float(np.nextafter(x, -_INF)), x) if Fraction(x) > exact else (x, float(np.nextafter(x, _INF)))
    if value.is_number:
        raise Unsupported(f"constant {value} has no interval enclosure here")
    raise Unsupported(f"not a number: {value}")


class _Compiler:
    def __init__(self, args: Sequence[sp.Symbol]):
        self.index = {a: i for i, a in enumerate(args)}
        self.program: list[tuple] = []  # (slot, op, operands)
        self.slots: dict[sp.Expr, int] = {}
        self.n_slots = len(args)

    def emit(self, e: sp.Expr) -> int:
        if e in self.index:
            return self.index[e]
        if e in self.slots:
            return self.slots[e]
        if e.is_Number or e is sp.pi:
            op, operands = "const", _constant(e)
        elif e.is_Add:
            op, operands = "add", tuple(self.emit(t) for t in e.args)
        elif e.is_Mul:
            op, operands = "mul", tuple(self.emit(t) for t in e.args)
        elif e.is_Pow:
            op, operands = self._pow(e)
        elif type(e) in _FUNCTIONS and len(e.args) == 1:
            op, operands = "fn", (type(e), self.emit(e.args[0]))
        else:
            raise Unsupported(f"{type(e).__name__} is not enclosed by numpy intervals")
        slot = self.n_slots
        self.n_slots += 1
        self.program.append((slot, op, operands))
        self.slots[e] = slot
        return slot

    def _pow(self, e: sp.Pow) -> tuple[str, tuple]:
        base, exp = e.args
        if exp.is_Integer:
            return "ipow", (self.emit(base), int(exp))
        if exp == sp.Rational(1, 2):
            return "sqrt", (self.emit(base),)
        if exp == sp.Rational(-1, 2):
            return "rsqrt", (self.emit(base),)
        raise Unsupported(f"power {e} with a non-integer exponent")


def _run(program: list[tuple], n_slots: int, outputs: list[int], args: Sequence[Interval]) -> list[Interval]:
    """Evaluate the program; scalars (parameters, constants) stay 0-d, so their products cost nothing."""
    with np.errstate(all="ignore"):
        return _run_program(program, n_slots, outputs, args)


def _run_program(program, n_slots, outputs, args) -> list[Interval]:
    vals: list[Interval | None] = [None] * n_slots
    for i, a in enumerate(args):
        lo = np.asarray(a[0], dtype=float)
        vals[i] = (lo, lo) if a[0] is a[1] else (lo, np.asarray(a[1], dtype=float))  # points stay points
    for slot, op, operands in program:
        if op == "const":
            lo, hi = np.float64(operands[0]), np.float64(operands[1])
            vals[slot] = (lo, lo) if lo == hi else (lo, hi)
        elif op in ("add", "mul"):
            fn = _add if op == "add" else _mul
            terms = sorted((vals[o] for o in operands), key=lambda v: v[0].ndim)  # scalars first
            acc = terms[0]
            for t in terms[1:]:
                acc = fn(acc, t)
            vals[slot] = acc
        elif op == "ipow":
            vals[slot] = _ipow(vals[operands[0]], operands[1])
        elif op == "sqrt":
            vals[slot] = _sqrt(vals[operands[0]])
        elif op == "rsqrt":
            vals[slot] = _recip(_sqrt(vals[operands[0]]))
        else:
            vals[slot] = _FUNCTIONS[operands[0]](vals[operands[1]])
    shape = np.broadcast_shapes(*(np.shape(a[0]) for a in args)) if args else ()
    out = []
    for o in outputs:
        lo, hi = vals[o]  # type: ignore[misc]
        out.append(_clean(np.broadcast_to(lo, shape), np.broadcast_to(hi, shape)))
    return out


def compile_intervals(exprs: Sequence[sp.Expr], args: Sequence[sp.Symbol]) -> IntervalFn:
    """Compile ``exprs`` to a function of interval arguments ``(lo, hi)`` (arrays) returning enclosures.

    Common subexpressions are evaluated once (a slot per distinct sympy node).
    Raises :class:`Unsupported` for an operation without an enclosure here.
    """
    comp = _Compiler(args)
    outputs = [comp.emit(sp.sympify(e, strict=True)) for e in exprs]
    program, n_slots = list(comp.program), comp.n_slots

    def call(*intervals: Interval) -> list[Interval]:
        return _run(program, n_slots, outputs, intervals)

    return call


def point(x: np.ndarray) -> Interval:
    """The degenerate intervals [x, x] (one object twice: products with a point cost two multiplications)."""
    x = np.asarray(x, dtype=float)
    return x, x
