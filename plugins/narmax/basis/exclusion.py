"""Per-output candidates: variables an output's model may not read (``narmax.regressors``' ``exclude``).

A multi-output candidate table is shared by every output: each output's lags are candidates of
every output. Sometimes a variable must stay out of one output's model though it belongs in
another's: the IMU's yaw rate ``imu_gz`` explains the odometry's ``odom_w`` one step ahead
better than the commands do (both measure the same turn), and a model of how ``odom_w``
responds to the commands must not read it (issue 31). ``exclude: {odom_w: [imu_gz]}`` leaves
every candidate with a factor of ``imu_gz`` (``imu_gz(k-1)``, ``cmd_v(k-1)*imu_gz(k-2)``) out
of ``odom_w``'s selection; the other outputs keep them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from plugins.narmax.terms import parse_term


def check_exclude(exclude: Mapping[str, Sequence[str]], outputs: Sequence[str], variables: Sequence[str]) -> None:
    """``ValueError`` echoing an ``exclude`` key that is not an output or a value that is not a variable."""
    bad_keys = [k for k in exclude if k not in outputs]
    if bad_keys:
        raise ValueError(f"exclude: {bad_keys} are not outputs; the outputs are {list(outputs)}")
    bad = sorted({v for vs in exclude.values() for v in vs if v not in variables})
    if bad:
        raise ValueError(f"exclude: {bad} are not variables of the candidates; they are {list(variables)}")


def allowed(candidates: Sequence[str], excluded: Sequence[str]) -> list[str]:
    """The candidates none of whose factors reads an ``excluded`` variable."""
    gone = set(excluded)
    return [c for c in candidates if not any(f.name in gone for f in parse_term(c))]


def candidate_groups(candidates: Sequence[str], outputs: Sequence[str],
                     exclude: Mapping[str, Sequence[str]]) -> list[tuple[list[str], list[str]]]:
    """``(outputs, candidates)`` groups: outputs with the same excluded variables share one candidate list."""
    groups: dict[tuple[str, ...], list[str]] = {}
    for out in outputs:
        groups.setdefault(tuple(sorted(set(exclude.get(out, ())))), []).append(out)
    return [(outs, allowed(candidates, key)) for key, outs in groups.items()]


def violations(terms: Mapping[str, Sequence[str]], exclude: Mapping[str, Sequence[str]]) -> list[str]:
    """``"output: term"`` for every selected term that reads a variable excluded for its output."""
    return [f"{out}: {t}" for out, ts in terms.items() for t in ts
            if t not in allowed([t], exclude.get(out, ()))]
