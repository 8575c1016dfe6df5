"""The formulas of the stability stage checked before anything runs: grammar and declared names.

A plant equation may use the states, the inputs ``v`` and ``omega`` and the
free parameters; a controller and a Lyapunov candidate the states and the
free parameters. The free parameters are the names the stage is told about:
the swept one and those given fixed ``values``. Every formula goes through
:func:`plugins.expressions.parse`, so a formula is mathematics and never code
(no ``eval``: sympy's ``parse_expr`` is not used anywhere); this module needs
neither sympy nor the stage, so validating a config stays fast.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from plugins.expressions import FUNCTIONS, ExpressionError, parse
from plugins.stability.presets import INPUT_NAMES, PLANT_PRESETS, STATE_NAMES

CANDIDATE_KEYWORDS: tuple[str, ...] = ("paper", "quadratic", "linearised")

Problem = tuple[tuple, str, str]  # (location in the params, message, the text at fault)


def _check(text: str, symbols: Iterable[str] | None, loc: tuple, what: str = "") -> list[Problem]:
    try:
        parse(text, symbols)
    except ExpressionError as exc:
        return [(loc, f"{what}: {exc}" if what else str(exc), text)]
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
    if not isinstance(plant, str):
        plant_names = (*STATE_NAMES, *INPUT_NAMES, *free)
        for state, text in plant.items():
            problems += _check(text, plant_names, ("plant", state))
    elif plant in PLANT_PRESETS:
        for state, text in PLANT_PRESETS[plant].items():
            problems += _check(text, (*STATE_NAMES, *INPUT_NAMES), ("plant",), f"preset {plant!r}, {state}'")
    controller_symbols = (*STATE_NAMES, *free) if controller_names else None
    for key, text in controller.items():
        problems += _check(text, controller_symbols, ("controller", key))
    if candidate not in CANDIDATE_KEYWORDS:
        problems += _check(candidate, (*STATE_NAMES, *free), ("candidate",),
                           f"not one of {', '.join(CANDIDATE_KEYWORDS)}, nor an expression")
    return problems
