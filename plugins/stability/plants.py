"""Door-traversal kinematics in polar coordinates, and the closed loop with a controller.

State ``x = (d, alpha, beta)`` with the signs of docs/conventions.md: ``d`` the
distance to the door centre O, ``alpha = theta - phi`` the heading relative to
the bearing ``phi`` of O, ``beta = phi - pi/2`` the angle of the line robot -> O
from the door normal. From the Cartesian unicycle ``x' = v cos(theta)``,
``y' = v sin(theta)``, ``theta' = omega`` (see :func:`derive_unicycle_polar`):

    d'     = -v cos(alpha)
    beta'  = -v sin(alpha) / d
    alpha' = omega + v sin(alpha) / d        (exact unicycle, preset ``unicycle``)

The paper (eqs. 2-4, preset ``paper``) writes ``alpha' = omega``: it drops the
``v sin(alpha)/d`` term, the rotation of the bearing to O as the robot moves.

A plant is a mapping state -> expression in the states and the inputs ``v`` and
``omega``; a controller maps ``v`` and ``omega`` to expressions in the states and
free parameters (such as ``K``). Substituting gives the closed loop ``x' = f(x)``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

from plugins.errors import InputError
from plugins.expressions import ExpressionError, parse
from plugins.stability.presets import INPUT_NAMES, PLANT_PRESETS, STATE_NAMES
from plugins.stability.presets import PAPER_CONTROLLER as PAPER_CONTROLLER  # re-exported


def symbol(name: str) -> sp.Symbol:
    """The real sympy symbol every module uses for ``name`` (so expressions compare equal)."""
    return sp.Symbol(name, real=True)


STATES: tuple[sp.Symbol, ...] = tuple(symbol(n) for n in STATE_NAMES)


def parse_formula(text: str | float | int, what: str, symbols: Iterable[str] | None = None) -> sp.Expr:
    """Parse ``text`` by the grammar of :mod:`plugins.expressions`, every name a real symbol.

    ``symbols`` limits the names (None: any name; the stage's parameters
    declare them before anything runs). Raises ``InputError`` naming ``what``
    when the text is not an expression of the grammar; nothing is evaluated.
    """
    if isinstance(text, int | float):
        return sp.Float(text) if isinstance(text, float) else sp.Integer(text)
    try:
        expr = parse(str(text), symbols)
    except ExpressionError as exc:
        raise InputError(f"{what}: {exc}") from None
    return expr.to_sympy({n: symbol(n) for n in expr.names})


@dataclass(frozen=True)
class Plant:
    """Open-loop kinematics: ``rhs[i]`` is the derivative of ``STATES[i]``."""

    name: str
    rhs: tuple[sp.Expr, ...]


def plant_from_spec(spec: str | Mapping[str, str]) -> Plant:
    """A plant from a preset name (``paper``, ``unicycle``) or a mapping state -> equation."""
    if isinstance(spec, str):
        if spec not in PLANT_PRESETS:
            raise InputError(f"unknown plant preset {spec!r}; expected one of {sorted(PLANT_PRESETS)} or a mapping")
        name, mapping = spec, PLANT_PRESETS[spec]
    else:
        name, mapping = "custom", dict(spec)
    if set(mapping) != set(STATE_NAMES):
        raise InputError(f"plant must give an equation for exactly the states {list(STATE_NAMES)}, got {sorted(mapping)}")
    rhs = tuple(parse_formula(mapping[n], f"plant equation for {n}'") for n in STATE_NAMES)
    return Plant(name=name, rhs=rhs)


@dataclass(frozen=True)
class ClosedLoop:
    """``x' = f(x; params)`` after substituting the controller into the plant.

    ``params`` are the free symbols other than the states (sorted by name),
    for example ``(K,)``.
    """

    plant: str
    f: tuple[sp.Expr, ...]
    controller: Mapping[str, sp.Expr]
    params: tuple[sp.Symbol, ...]

    def at_origin(self) -> tuple[sp.Expr, ...]:
        """f at the equilibrium candidate d = alpha = beta = 0; ``nan`` where f is singular there.

        The closed loop is an equilibrium at the origin when every entry is 0.
        Singular entries (a 1/d the controller does not cancel, as with the
        Table 2 model v = d/40 + 1/10) are ``nan``.
        """
        zero = dict.fromkeys(STATES, 0)
        return tuple(_finite_or_nan(sp.cancel(e).subs(zero)) for e in self.f)

    def is_equilibrium_at_origin(self) -> bool:
        """True when f(0) = 0 for every value of the parameters."""
        return all(tidy(e) == 0 for e in self.at_origin())

    def jacobian_at_origin(self) -> sp.Matrix:
        """The linearisation A = df/dx at the origin, symbolic in ``params`` (``nan`` where singular).

        Simplified once per loop (the candidate and the stage's derivation table both ask).
        """
        return _jacobian_at_origin(self.f)


@lru_cache(maxsize=16)
def _jacobian_at_origin(f: tuple[sp.Expr, ...]) -> sp.Matrix:
    """A = df/dx(0) for the closed loop ``f`` (immutable: one shared object per loop)."""
    jac = sp.Matrix(f).jacobian(sp.Matrix(STATES))
    zero = dict.fromkeys(STATES, 0)
    return sp.ImmutableMatrix(jac.applyfunc(lambda e: tidy(_finite_or_nan(sp.cancel(e).subs(zero)))))


def _finite_or_nan(value: sp.Expr) -> sp.Expr:
    if value.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
        return sp.nan
    return tidy(value)


#: The largest expression :func:`tidy` simplifies, in sympy's ``count_ops``. Measured on the shared
#: 2-core machine (sympy 1.14), expressions whose function arguments are single terms: 103
#: operations (20 products sin(x)*cos(y)) 1.1 s, 167 (a 20-term polynomial times sin(alpha)) 0.4 s;
#: 528 to 617 (a 91-term polynomial beside sin(alpha)/K) 5 to 10 s. The main job's: at most 12.
MAX_SIMPLIFY_OPS = 100


def simplify_is_bounded(expr: sp.Expr) -> bool:
    """Whether ``sympy.simplify`` is cheap on ``expr``, decided from its shape alone (never a clock).

    True when ``expr`` has at most :data:`MAX_SIMPLIFY_OPS` operations and the argument of
    every function (and the base of every root) is a single term without functions:
    ``sin(alpha)``, ``cos(d*beta)``, ``sqrt(d)``, not ``sin(alpha + beta)`` or ``sin(sin(d))``.
    simplify's trigsimp rewrites ``sin`` of a sum of n terms as 2^(n-1) products and factors
    them, and works through nested calls level by level: ``sin`` of the ten monomials of degree
    up to 3 in d, alpha, beta ran past 120 s, ``sin((d+alpha+beta)^3)`` past 400 s, 99 nested
    ``sin(`` past 60 s (issue 29), while 20 nested took over 20 s and a 7-term argument 7 s.
    """
    if sp.count_ops(expr) > MAX_SIMPLIFY_OPS:
        return False
    for node in sp.preorder_traversal(expr):
        if _is_call(node):
            inner = (node.base,) if isinstance(node, sp.Pow) else node.args
            if any(isinstance(a, sp.Add) or any(map(_is_call, sp.preorder_traversal(a))) for a in inner):
                return False
    return True


def _is_call(node: sp.Basic) -> bool:
    """A function call (``sin``, ``Abs``, ``Min``) or a root (a power with a non-integer exponent)."""
    return isinstance(node, sp.Function | sp.Min | sp.Max) or (isinstance(node, sp.Pow) and not node.exp.is_Integer)


def tidy(expr: sp.Expr) -> sp.Expr:
    """``sympy.simplify(expr)`` where that is cheap (:func:`simplify_is_bounded`), else ``expr`` as given.

    The closed loop is differentiated and evaluated numerically, which needs no simplification;
    simplify makes the derivation table readable and lets the equilibrium check see identities
    such as ``sin(K)^2 + cos(K)^2 - 1 = 0``. A formula beyond the bound is used as
    :func:`closed_loop` cancelled it (the same values; its table shows it unsimplified, and an
    equilibrium hidden behind such an identity is reported as none), with the same result on
    every machine and at every load. The main job's expressions are all within the bound, so its
    outputs are byte-identical to those of the unconditional simplify.
    """
    return sp.simplify(expr) if simplify_is_bounded(expr) else expr


def closed_loop(plant: Plant, controller: Mapping[str, sp.Expr | str]) -> ClosedLoop:
    """Substitute ``v`` and ``omega`` into the plant and cancel (so v = d/K makes -v sin(alpha)/d regular).

    Raises ``InputError`` when the controller lacks an input the plant uses.
    """
    ctrl = {
        k: (parse_formula(e, f"controller {k}") if not isinstance(e, sp.Expr) else e)
        for k, e in controller.items()
    }
    unknown = set(ctrl) - set(INPUT_NAMES)
    if unknown:
        raise InputError(f"controller keys must be among {list(INPUT_NAMES)}, got {sorted(unknown)}")
    subs = {symbol(k): e for k, e in ctrl.items()}
    f = []
    for e in plant.rhs:
        closed = e.subs(subs, simultaneous=True)
        missing = {s.name for s in closed.free_symbols} & set(INPUT_NAMES)
        if missing:
            raise InputError(f"controller gives no expression for {sorted(missing)}, which plant {plant.name!r} uses")
        f.append(tidy(sp.cancel(sp.expand(closed))))
    params = sorted(
        {s for e in f for s in e.free_symbols} - set(STATES), key=lambda s: s.name
    )
    return ClosedLoop(plant=plant.name, f=tuple(f), controller=ctrl, params=tuple(params))


def derive_unicycle_polar() -> dict[str, sp.Expr]:
    """Derive d', alpha', beta' from the Cartesian unicycle with sympy (the check behind the presets).

    Robot at ``(x, y)`` with heading ``theta``, door centre at the origin, door
    normal ``+y``: ``phi = atan2(-y, -x)``, ``d = |(x, y)|``,
    ``alpha = theta - phi``, ``beta = phi - pi/2``. Returns the time
    derivatives expressed in ``d, alpha, beta, v, omega``.
    """
    t = sp.Symbol("t", real=True)
    v, w = symbol("v"), symbol("omega")
    d, alpha, beta = STATES
    x, y, th = (sp.Function(n, real=True)(t) for n in ("x", "y", "theta"))
    rates = {x.diff(t): v * sp.cos(th), y.diff(t): v * sp.sin(th), th.diff(t): w}
    phi = sp.atan2(-y, -x)
    dist = sp.sqrt(x**2 + y**2)
    exprs = {"d": dist, "alpha": th - phi, "beta": phi - sp.pi / 2}
    # Back to polar: x = -d cos(phi), y = -d sin(phi), phi = beta + pi/2, theta = alpha + phi.
    ph = beta + sp.pi / 2
    back = {x: -d * sp.cos(ph), y: -d * sp.sin(ph), th: alpha + ph}
    out = {}
    for name, e in exprs.items():
        rate = e.diff(t).subs(rates).subs(back)
        out[name] = sp.simplify(sp.trigsimp(sp.simplify(rate.subs(sp.Abs(d), d))), rational=True)
    return {k: sp.simplify(v_.subs(sp.sqrt(d**2), d)) for k, v_ in out.items()}
