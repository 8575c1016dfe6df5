"""The formulas of the stability stage checked before anything runs: grammar and declared names.

A plant equation may use the states, the inputs ``v`` and ``omega`` and the
free parameters; a controller and a Lyapunov candidate the states and the
free parameters. The free parameters are the names the stage is told about:
the swept one and those given fixed ``values``. Every formula goes through
:func:`plugins.expressions.parse`, so a formula is mathematics and never code
(no ``eval``: sympy's ``parse_expr`` is not used anywhere); this module needs
neither sympy nor the stage, so validating a config stays fast.

Formulas that parse can still make the stage's symbolic work explode: the
stage substitutes the controller into the plant, builds V (for the paper's
candidate, the sum of the squared closed-loop equations) and differentiates
it, expanding each step. :func:`vdot_size` bounds the expansion of V-dot from
the parse trees (:class:`plugins.expressions.Size`) before anything is built,
and :func:`formula_problems` refuses a V-dot that may exceed
:data:`MAX_VDOT_TERMS` terms, positioned at the formula that makes it big.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from plugins.expressions import FUNCTIONS, Expr, ExpressionError, Size, parse
from plugins.stability.presets import INPUT_NAMES, PLANT_PRESETS, STATE_NAMES

CANDIDATE_KEYWORDS: tuple[str, ...] = ("paper", "quadratic", "linearised")

#: Largest closed-loop equation and V-dot the stage derives, as bounds on the terms of their
#: expansions (which ignore cancellation, so they exceed the true counts, by up to 50x for the
#: paper's candidate). The stage's symbolic work (closed loop with simplify, V, V-dot, its gradient
#: and Hessian, compiled to numpy and ball arithmetic) grows faster than these counts. Measured on
#: the shared 2-core machine with omega = beta/2 - alpha/4 + (d+alpha+beta)^n/100 and one K: paper
#: plant and V, n = 4 (bound 3,002) 30 s, n = 8 (47,726) 107 s; unicycle and x^T P x, n = 8 (closed
#: loop 48 terms) 26 s, n = 16 (156) 111 s. The limits keep every accepted formula to about two
#: minutes of symbolic work; the issue's (d+alpha+beta)^100 (5,153 and 7e9) ran for hours.
#: The main job's bounds: 3 terms per equation, 32 terms of V-dot.
MAX_LOOP_TERMS = 100
MAX_VDOT_TERMS = 5_000
#: Deepest nesting of function calls in a closed-loop equation or a candidate (``sin(sin(d))`` is 2).
#: The stage differentiates V-dot twice more (its gradient and Hessian), and each derivative of a
#: chain of n calls multiplies its size by about n. Measured on the shared 2-core machine, the
#: whole stage (paper plant and V, grid 11, one K) with omega = beta/2 - alpha/4 + sin(...(d))/100:
#: 10 nested 4 s, 20 nested 20 s (in sympy's diff, growing as n^2.3); the issue's 99 nested would take
#: over ten minutes by that growth. Written formulas nest 1 or 2 deep.
MAX_CALL_DEPTH = 10
#: The linearised candidate x^T P x, for its size (P's entries are parameters).
_LINEARISED = "P_00*d^2 + P_11*alpha^2 + P_22*beta^2 + 2*P_01*d*alpha + 2*P_02*d*beta + 2*P_12*alpha*beta"

Problem = tuple[tuple, str, str]  # (location in the params, message, the text at fault)


def _check(text: str, symbols: Iterable[str] | None, loc: tuple, what: str = "",
           parsed: dict[tuple, Expr] | None = None) -> list[Problem]:
    try:
        expr = parse(text, symbols)
    except ExpressionError as exc:
        return [(loc, f"{what}: {exc}" if what else str(exc), text)]
    if parsed is not None:
        parsed[loc] = expr
    return []


def free_name_problems(free: Mapping[str, tuple]) -> list[Problem]:
    """Free parameters must be plain names that no state, input or function already uses."""
    taken = {*STATE_NAMES, *INPUT_NAMES, *FUNCTIONS}
    problems = []
    for name, loc in free.items():
        if not name.isidentifier() or name.startswith("__"):
            problems.append((loc, f"{name!r} is not a symbol name (letters, digits, '_')", name))
        elif name in taken:
            problems.append((loc, f"{name!r} is already a state, an input or a function", name))
    return problems


def formula_problems(
    plant: str | Mapping[str, str],
    controller: Mapping[str, str],
    candidate: str,
    free: Iterable[str],
    *,
    controller_names: bool = True,
) -> list[Problem]:
    """Every formula that is outside the grammar or uses a name it may not, as ``(loc, message, text)``.

    ``controller_names=False`` checks the controller's grammar only: the
    default controller, which upstream models replace, may name a parameter
    (``K``) that a sweep over another name does not declare.
    """
    free = tuple(free)
    problems: list[Problem] = []
    parsed: dict[tuple, Expr] = {}  # the formulas the user wrote, by location
    if not isinstance(plant, str):
        plant_names = (*STATE_NAMES, *INPUT_NAMES, *free)
        for state, text in plant.items():
            problems += _check(text, plant_names, ("plant", state), parsed=parsed)
    elif plant in PLANT_PRESETS:
        for state, text in PLANT_PRESETS[plant].items():
            problems += _check(text, (*STATE_NAMES, *INPUT_NAMES), ("plant",), f"preset {plant!r}, {state}'")
    controller_symbols = (*STATE_NAMES, *free) if controller_names else None
    for key, text in controller.items():
        problems += _check(text, controller_symbols, ("controller", key), parsed=parsed)
    if candidate not in CANDIDATE_KEYWORDS:
        problems += _check(candidate, (*STATE_NAMES, *free), ("candidate",),
                           f"not one of {', '.join(CANDIDATE_KEYWORDS)}, nor an expression", parsed)
    if not problems:
        problems += _depth_problems(plant, controller, parsed)
    if not problems:
        problems += _size_problems(plant, controller, candidate, free, parsed)
    return problems


def call_depth(expr: Expr, names: Mapping[str, int] | None = None) -> int:
    """How deep function calls nest in ``expr`` (``sin(cos(d))``: 2), a name counting ``names[name]``.

    ``names`` gives the depth of what a name stands for (a controller substituted for ``omega``);
    the tree is walked with a stack, since long sums are deep.
    """
    names = names or {}
    deepest, stack = 0, [(expr.tree, 0)]
    while stack:
        node, depth = stack.pop()
        kind = node[0]
        if kind == "name":
            deepest = max(deepest, depth + names.get(node[1], 0))
        elif kind == "call":
            deepest = max(deepest, depth + 1)
            stack.extend((a, depth + 1) for a in node[2])
        elif kind == "neg":
            stack.append((node[1], depth))
        elif kind != "num":
            stack.extend(((node[1], depth), (node[2], depth)))
    return deepest


def _depth_problems(plant: str | Mapping[str, str], controller: Mapping[str, str],
                    parsed: dict[tuple, Expr]) -> list[Problem]:
    """A written formula, or the closed loop (the plant around the controller), nesting calls too deep."""
    message = (f"(at most {MAX_CALL_DEPTH}): the stage differentiates V-dot twice, and each derivative of a "
               "chain of calls grows with its length; write the formula with fewer nested calls")
    problems = [(loc, f"function calls nest {call_depth(e)} deep {message}", e.text)
                for loc, e in parsed.items() if call_depth(e) > MAX_CALL_DEPTH]
    if problems:
        return problems
    equations = PLANT_PRESETS[plant] if isinstance(plant, str) else plant
    inputs = {k: call_depth(parse(t)) for k, t in controller.items() if k in INPUT_NAMES}
    loop = max((call_depth(parse(t), inputs) for t in equations.values()), default=0)
    if loop <= MAX_CALL_DEPTH:
        return []
    loc, expr = max(parsed.items(), key=lambda item: call_depth(item[1]))
    return [(loc, f"with this formula, function calls nest {loop} deep in the closed loop {message}", expr.text)]


def _size_problems(plant: str | Mapping[str, str], controller: Mapping[str, str], candidate: str,
                   free: tuple[str, ...], parsed: dict[tuple, Expr]) -> list[Problem]:
    """V-dot's bound beyond :data:`MAX_VDOT_TERMS`, blamed on the written formula of most terms."""
    equations = PLANT_PRESETS[plant] if isinstance(plant, str) else plant
    if set(equations) != set(STATE_NAMES):
        return []  # the stage reports the missing equation
    env = _env(free)
    sizes = {k: parse(text).size(env) for k, text in controller.items() if k in INPUT_NAMES}
    cand = parsed.get(("candidate",), candidate)
    vdot, loop, _ = vdot_size({k: parse(t) for k, t in equations.items()}, sizes, cand, free)
    if not parsed or not size_problem(vdot, loop, ""):
        return []
    loc, expr = max(parsed.items(), key=lambda item: (item[1].size().terms, item[1].size().degree))
    return [(loc, size_problem(vdot, loop, "with this formula"), expr.text)]


def _env(free: Iterable[str]) -> dict[str, Size]:
    """States vary along the flow; free parameters and everything else named are constants along it."""
    env = {name: Size.variable(name, differentiable=False) for name in free}
    env.update({name: Size.variable(name) for name in STATE_NAMES})
    return env


def vdot_size(plant: Mapping[str, Expr], controller: Mapping[str, Size], candidate: str | Expr,
              free: Iterable[str]) -> tuple[Size, tuple[Size, ...], Size]:
    """Bounds on the expansions of V-dot, of the closed loop's equations and of V (in that order).

    ``plant`` maps each state to its parsed equation, ``controller`` the
    inputs to the sizes of their expressions; ``candidate`` is a keyword or a
    parsed expression. V-dot = sum_i dV/dx_i f_i, so its terms are at most
    sum_i (terms of dV/dx_i) (terms of f_i).
    """
    free = tuple(free)
    env = _env(free)
    f = tuple(plant[s].size({**env, **controller}) for s in STATE_NAMES)
    if candidate == "paper":
        v = f[0].power(2) + f[1].power(2) + f[2].power(2)
    elif candidate == "quadratic":
        v = parse("d^2 + alpha^2 + beta^2").size(env)
    elif candidate == "linearised":
        v = parse(_LINEARISED).size({**env, **_env(n for n in _names(_LINEARISED) if n.startswith("P_"))})
    else:
        v = (candidate if isinstance(candidate, Expr) else parse(candidate)).size(env)
    dv = Size(max(v.degree - 1, 0), v.dterms, v.dterms, v.variables)
    parts = []
    for fi in f:
        if _polynomial(v) and _polynomial(fi):  # then the monomial bound of Size's product holds
            parts.append(dv * fi)
        else:  # dV/dx_i holds factors V does not (g'(u) of a function g): the product bound alone
            parts.append(Size(v.degree + fi.degree + 1, dv.terms * fi.terms, dv.terms * fi.terms,
                              v.variables | fi.variables))
    return Size(max(p.degree for p in parts), sum(p.terms for p in parts), sum(p.dterms for p in parts),
                frozenset().union(*(p.variables for p in parts))), f, v


def _polynomial(size: Size) -> bool:
    return all(isinstance(name, str) for name in size.variables)


def _names(text: str) -> frozenset[str]:
    return parse(text).names


def size_problem(vdot: Size, loop: Sequence[Size], what: str) -> str:
    """Why a V-dot or closed loop of these sizes is beyond the stage (naming ``what`` makes it big), or ``""``."""
    worst = max(f.terms for f in loop)
    if worst > MAX_LOOP_TERMS:
        found = f"a closed-loop equation may have {_count(worst)} terms when expanded (at most {MAX_LOOP_TERMS:,})"
    elif vdot.terms > MAX_VDOT_TERMS:
        found = f"V-dot may have {_count(vdot.terms)} terms when expanded (at most {MAX_VDOT_TERMS:,})"
    else:
        return ""
    return f"{what}: {found}; the symbolic derivation would take hours or exhaust memory: use a formula of lower degree"


def _count(n: int) -> str:
    return f"{n:,}" if n < 10**9 else f"about {n:.1e}"
