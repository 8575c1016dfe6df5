"""V-dot = grad V . f, derived with sympy and compiled for fast sweeps.

A sweep evaluates V-dot for many values of a parameter (K) on the same grid.
Every candidate and closed loop we meet is a polynomial in the parameter, its
reciprocal and the candidate's aux values (the entries of P), with
coefficients that depend on the state only::

    Vdot(x; K) = sum_m  s_m(K) * c_m(x)

so the coefficient arrays ``c_m`` are computed once per grid chunk and the
whole sweep is one matrix product ``S @ C`` (:class:`Separable`). Expressions
that do not split this way are evaluated directly, one value at a time.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import sympy as sp

from plugins.stability.candidates import Candidate
from plugins.stability.plants import STATES, ClosedLoop


@dataclass(frozen=True)
class Derivation:
    """The closed loop, V and V-dot, symbolic, plus the per-state terms (cf. the paper's eqs. 13-15)."""

    f: tuple[sp.Expr, ...]
    v: sp.Expr
    vdot: sp.Expr
    terms: tuple[sp.Expr, ...]  # dV/dx_i * f_i
    params: tuple[sp.Symbol, ...]
    aux: tuple[sp.Symbol, ...]

    def rows(self) -> list[dict[str, str]]:
        """One row per shown quantity: name, sympy string, LaTeX."""
        names = [f"{s.name}'" for s in STATES]
        items = [*zip(names, self.f, strict=True), ("V", self.v), ("Vdot", self.vdot)]
        items += [(f"dV/d{s.name} * {s.name}'", t) for s, t in zip(STATES, self.terms, strict=True)]
        return [{"quantity": n, "expression": str(e), "latex": sp.latex(e)} for n, e in items]


def derive(loop: ClosedLoop, cand: Candidate) -> Derivation:
    """V-dot of ``cand`` along ``loop``: sum over states of dV/dx_i * f_i."""
    terms = tuple(sp.expand(sp.diff(cand.expr, s) * f) for s, f in zip(STATES, loop.f, strict=True))
    vdot = sp.expand(sum(terms))
    return Derivation(loop.f, cand.expr, vdot, terms, loop.params, cand.aux)


ArrayFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Separable:
    """``expr(x; p) = sum_m scalar_m(p) * coeff_m(x)``, compiled.

    ``scalars(values)`` gives the (n_values, n_terms) matrix S for a list of
    parameter assignments; ``coefficients(d, alpha, beta)`` gives the
    (n_terms, n_points) matrix C for flat state arrays. ``expr`` is kept for
    the direct fallback and for interval evaluation.
    """

    expr: sp.Expr
    symbols: tuple[sp.Symbol, ...]  # parameters and aux, in the order ``scalars`` expects
    scalar_fn: Callable[..., Sequence[float]] | None
    coeff_fns: tuple[ArrayFn, ...]

    @cached_property
    def direct_fn(self) -> Callable[..., np.ndarray]:
        """``expr`` as one numpy function of (states, symbols), compiled on first use.

        Only expressions that do not split need it (and tests comparing both ways): the
        lambdify with ``cse`` of a large V-dot was a tenth of the analysis's symbolic work.
        """
        return sp.lambdify((*STATES, *self.symbols), self.expr, "numpy", cse=True)

    @property
    def split(self) -> bool:
        return self.scalar_fn is not None

    def scalars(self, values: Sequence[Mapping[sp.Symbol, float]]) -> np.ndarray:
        assert self.scalar_fn is not None
        rows = [np.asarray(self.scalar_fn(*[v[s] for s in self.symbols]), dtype=float) for v in values]
        return np.vstack(rows)

    def coefficients(self, d: np.ndarray, alpha: np.ndarray, beta: np.ndarray) -> np.ndarray:
        out = np.empty((len(self.coeff_fns), d.size))
        for i, fn in enumerate(self.coeff_fns):
            out[i] = fn(d, alpha, beta)  # broadcasts constants
        return out

    def coefficients_on(self, d: np.ndarray, alpha: np.ndarray, beta: np.ndarray,
                        out: np.ndarray | None = None) -> np.ndarray:
        """:meth:`coefficients` on a tensor grid given as broadcastable axes: (n_terms, points), C order.

        ``d, alpha, beta`` of shapes (nd, 1, 1), (1, na, 1), (1, 1, nb): each function of the
        state is evaluated by numpy broadcasting, so sin(alpha) is computed na times rather than
        nd*na*nb times; every element is the same operation on the same numbers as in
        :meth:`coefficients` on the flattened grid, so the values are identical. ``out``: an
        (n_terms, points) array to fill (reused from block to block by the sweeps).
        """
        shape = np.broadcast_shapes(d.shape, alpha.shape, beta.shape)
        if out is None:
            out = np.empty((len(self.coeff_fns), int(np.prod(shape))))
        for i, fn in enumerate(self.coeff_fns):
            out[i] = np.broadcast_to(fn(d, alpha, beta), shape).reshape(-1)
        return out

    def evaluate(self, values: Sequence[Mapping[sp.Symbol, float]], d, alpha, beta) -> np.ndarray:
        """(n_values, n_points) values of the expression at flat state arrays."""
        if self.split:
            return self.scalars(values) @ self.coefficients(d, alpha, beta)
        return np.vstack(
            [np.broadcast_to(self.direct_fn(d, alpha, beta, *[v[s] for s in self.symbols]), d.shape) for v in values]
        )


def compile_separable(expr: sp.Expr, params: Sequence[sp.Symbol], aux: Sequence[sp.Symbol]) -> Separable:
    """Split ``expr`` into parameter-by-state products and lambdify both sides to numpy."""
    symbols = (*params, *aux)
    gens = [*params, *[1 / p for p in params], *aux]
    scalar_fn = None
    coeff_fns: tuple[ArrayFn, ...] = ()
    if gens:
        try:
            poly = sp.Poly(sp.expand(expr), *gens)
        except sp.PolynomialError:
            poly = None
        if poly is not None and not any(c.has(*symbols) for _, c in poly.terms()):
            monos = [sp.Mul(*[g**k for g, k in zip(gens, m, strict=True)]) for m, _ in poly.terms()]
            scalar_fn = sp.lambdify(symbols, monos, "numpy")
            coeff_fns = tuple(sp.lambdify(STATES, c, "numpy", cse=True) for _, c in poly.terms())
    else:
        scalar_fn = sp.lambdify((), [sp.Integer(1)], "numpy")
        coeff_fns = (sp.lambdify(STATES, expr, "numpy", cse=True),)
    return Separable(expr, tuple(symbols), scalar_fn, coeff_fns)
