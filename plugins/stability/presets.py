"""Names and preset equations of the stability stage, as plain strings (no sympy).

Kept apart from :mod:`plugins.stability.plants` so that registering the stage and
validating its parameters does not import sympy.
"""

from __future__ import annotations

STATE_NAMES: tuple[str, ...] = ("d", "alpha", "beta")
INPUT_NAMES: tuple[str, ...] = ("v", "omega")

#: Plant presets: state -> right-hand side (strings parsed with sympy).
PLANT_PRESETS: dict[str, dict[str, str]] = {
    "paper": {
        "d": "-v*cos(alpha)",
        "alpha": "omega",
        "beta": "-v*sin(alpha)/d",
    },
    "unicycle": {
        "d": "-v*cos(alpha)",
        "alpha": "omega + v*sin(alpha)/d",
        "beta": "-v*sin(alpha)/d",
    },
}

#: The paper's candidate controller (Table 3): the v model of Table 2 without its
#: constant and with the denominator 40 replaced by the free parameter K.
PAPER_CONTROLLER: dict[str, str] = {"v": "d/K", "omega": "beta/2 - alpha/4"}

#: Rules for choosing the swept value.
SELECT_RULES: tuple[str, ...] = ("smallest_pass", "smallest_certified", "largest_pass")
