"""Synthetic systems shared by the narmax tests."""

import numpy as np
import polars as pl
import pytest


def narx_series(n: int = 600, seed: int = 0, start_at_rest: bool = True) -> pl.DataFrame:
    """y(k) = -0.605 y(k-1) - 0.163 y(k-2)^2 + 0.588 u(k-1) - 0.240 u(k-2), noise free."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    if start_at_rest:
        u[:3] = 0.0
    else:
        y[:2] = rng.uniform(-0.5, 0.5, 2)
    for k in range(2, n):
        y[k] = -0.605 * y[k - 1] - 0.163 * y[k - 2] ** 2 + 0.588 * u[k - 1] - 0.240 * u[k - 2]
    return pl.DataFrame({"u": u, "y": y})


def door_controls(n: int = 400, seed: int = 1) -> pl.DataFrame:
    """The paper's hard-wired controller on random (d, alpha, beta): v = d/40 + 1/10, omega = beta/2 - alpha/4."""
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.2, 4.0, n)
    alpha = rng.uniform(-1.5, 1.5, n)
    beta = rng.uniform(-1.5, 1.5, n)
    return pl.DataFrame(
        {
            "episode": np.repeat(np.arange(4), n // 4),
            "d": d,
            "alpha": alpha,
            "beta": beta,
            "v": d / 40 + 0.1,
            "omega": beta / 2 - alpha / 4,
        }
    )


TRUE_NARX = {"y(k-1)": -0.605, "y(k-2)^2": -0.163, "u(k-1)": 0.588, "u(k-2)": -0.240}


@pytest.fixture
def make_narx():
    return narx_series


@pytest.fixture
def true_narx() -> dict[str, float]:
    return dict(TRUE_NARX)


@pytest.fixture
def narx() -> pl.DataFrame:
    return narx_series()


@pytest.fixture
def door() -> pl.DataFrame:
    return door_controls()
