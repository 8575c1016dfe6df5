"""Issue 31: the compare plot no longer opens on log.files_read (a count, the same in every run)."""

from pipeline.ui.views import default_metric


def test_the_compare_plot_opens_on_a_measurement_that_differs_between_the_runs():
    values = {
        "log.files_read": {"r1": 1, "r2": 1},
        "terms.rows": {"r1": 1678, "r2": 1500},
        "response.odom_v.unexplained": {"r1": 0.01, "r2": 0.01},
        "validate.odom_v.free_run.rrse": {"r1": 0.037, "r2": 0.041},
        "log.seconds": {"r1": 2.1, "r2": 0.1},
    }
    assert default_metric(list(values), values) == "validate.odom_v.free_run.rrse"
    same = {k: v for k, v in values.items() if k != "validate.odom_v.free_run.rrse"}
    assert default_metric(list(same), same) == "response.odom_v.unexplained"  # a float, though equal
    counts = {"log.files_read": {"r1": 1, "r2": 1}, "terms.rows": {"r1": 3, "r2": 4}, "log.seconds": {"r1": 1.0}}
    assert default_metric(list(counts), counts) == "terms.rows"
    assert default_metric(["log.seconds"], {"log.seconds": {"r1": 1.0}}) == "log.seconds"
    assert default_metric([], {}) is None
