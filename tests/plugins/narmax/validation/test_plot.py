"""The validation figure: a panel per output, real and predicted values, episode starts, diverged runs."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from matplotlib.image import imread

from plugins.narmax.validation.plot import DPI, plot_context, plot_validation, validation_figure


def predictions(n: int = 50) -> pl.DataFrame:
    """Two outputs; d's free run diverges to inf then NaN; episode b starts at row 30, with a gap at k 40 -> 45."""
    k = np.r_[np.arange(30), np.arange(10), np.arange(15, 25)]
    episode = ["a"] * 30 + ["b"] * 20
    actual = np.linspace(0, 1, n)
    diverged = np.r_[np.linspace(0, 1, 10), np.full(n - 20, np.inf), np.full(10, np.nan)]
    frames = [
        pl.DataFrame({"episode": episode, "k": k, "output": out, "actual": actual, "predicted": pred, "mode": mode})
        for out, pred in (("d", diverged), ("v", 0.9 * actual))
        for mode in ("one_step", "free_run")
    ]
    return pl.concat(frames).with_columns(pl.col("k").cast(pl.Int64))


def lines(ax) -> dict[str, np.ndarray]:
    """The drawn lines by label, without the fit the legend adds ("free run (fit 90.0%)" -> "free run")."""
    return {line.get_label().split(" (fit")[0]: np.asarray(line.get_ydata(), dtype=np.float64)
            for line in ax.get_lines() if not line.get_label().startswith("_")}


def test_one_panel_per_output_with_real_and_both_predictions():
    df = predictions()
    fig = validation_figure(df, title="check")
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == ["d", "v"]
    v = lines(axes[1])
    assert set(v) == {"real", "one step ahead", "free run"}
    np.testing.assert_array_equal(v["real"], np.linspace(0, 1, 50))
    np.testing.assert_allclose(v["free run"], 0.9 * np.linspace(0, 1, 50))
    assert fig.get_suptitle() == "check"


def test_episode_starts_and_gaps_are_marked():
    fig = validation_figure(predictions())
    starts = sorted(line.get_xdata()[0] for line in fig.get_axes()[1].get_lines() if line.get_label().startswith("_"))
    assert starts == [30, 40]  # episode b, then the gap k 9 -> 15


@pytest.mark.slow
def test_diverged_free_run_is_drawn_where_finite_and_the_range_stays_the_real_values():
    ax = validation_figure(predictions()).get_axes()[0]
    free = lines(ax)["free run"]
    np.testing.assert_allclose(free[:10], np.linspace(0, 1, 10))
    assert np.isnan(free[10:]).all()  # inf drawn as a gap, never as a value
    assert ax.get_ylim() == (-0.5, 1.5)  # the real values' range, +-50%
    assert any("leave the plotted range" in t.get_text() for t in ax.texts)
    assert not validation_figure(predictions()).get_axes()[1].texts  # v stays inside: no note, no limit


def test_the_png_is_the_figure_at_its_size(tmp_path):
    path = plot_validation(predictions(), tmp_path / "sub" / "v.png")
    image = imread(path)
    assert image.shape[:2] == (round(2 * 2.6 * DPI), 10 * DPI)
    assert image[..., :3].min() < 0.2  # something dark was drawn (the real line, the text)


def context(df: pl.DataFrame) -> pl.DataFrame:
    """The validation data the predictions came from: 20 Hz epoch times, one input."""
    rows = df.filter((pl.col("output") == "v") & (pl.col("mode") == "one_step")).select("episode", "k")
    t = 1_720_000_000.0 + 0.05 * rows["k"].cast(pl.Float64) + pl.Series([0.0] * 30 + [100.0] * 20)
    return plot_context(rows.with_columns(t=t, u=rows["k"].cast(pl.Float64) / 10, name=pl.lit("x")),
                        "episode", "k", "t", ["u", "name"])


def test_with_the_data_time_is_on_the_x_axis_the_inputs_in_a_last_panel_and_the_fit_in_the_legend():
    """Issue 31: the validation plot had sample numbers on its x axis, no inputs and no fit %."""
    df = predictions()
    fig = validation_figure(df, context=context(df))
    axes = fig.get_axes()
    assert [ax.get_ylabel() for ax in axes] == ["d", "v", "inputs"]
    assert axes[-1].get_xlabel().startswith("time (s")
    real = [line for line in axes[1].get_lines() if line.get_label() == "real"][0]
    x = np.asarray(real.get_xdata())
    np.testing.assert_allclose(x[:30], 0.05 * np.arange(30), atol=1e-6)  # seconds from the first validation row
    np.testing.assert_allclose(x[30], x[29] + 0.05, atol=1e-6)  # episode b chained one step after a
    labels = [line.get_label() for line in axes[1].get_lines() if not line.get_label().startswith("_")]
    a = np.linspace(0, 1, 50)
    fit = 100 * (1 - np.linalg.norm(0.1 * a) / np.linalg.norm(a - a.mean()))  # predicted = 0.9 actual
    assert f"free run (fit {fit:.1f}%)" in labels and f"one step ahead (fit {fit:.1f}%)" in labels
    assert [line.get_label() for line in axes[2].get_lines() if not line.get_label().startswith("_")] == ["u"]
