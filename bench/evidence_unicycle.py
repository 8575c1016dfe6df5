"""Evidence for issue 13: is the perception models' free-run failure one of model structure?

Integrates the exact unicycle kinematics (docs/conventions.md) from the real first scan of
every gap-free segment of the validation runs, fed only the real commands, exactly as
``narmax.validate`` runs a model free (reset at each segment start, L = 1), and prints the
pooled Spearman correlation per feature; then the same without the ``v sin(alpha)/d`` term
(the paper's plant, eqs. 2-4). No fitting: this measures the structure alone.

    pipe run configs/door_perception.yaml
    pipe show configs/door_perception.yaml check_features --output /tmp/check.parquet
    python bench/evidence_unicycle.py /tmp/check.parquet
"""

from __future__ import annotations

import sys

import numpy as np
import polars as pl

from plugins.narmax.simulation.prediction import segments_from_frame
from plugins.narmax.validation.metrics import regression_metrics


def integrate(seg, dt: np.ndarray, exact: bool) -> dict[str, np.ndarray]:
    """Euler steps of the kinematics over every segment at once (commands at k-1 drive k)."""
    d, a, b = (seg.data[c].copy() for c in ("d", "alpha", "beta"))
    v, w = seg.data["v"], seg.data["omega"]
    for k in range(1, seg.horizon):
        turn = v[k - 1] * np.sin(a[k - 1]) / d[k - 1]
        h = dt[k - 1]
        d[k] = d[k - 1] - h * v[k - 1] * np.cos(a[k - 1])
        a[k] = a[k - 1] + h * (w[k - 1] + (turn if exact else 0.0))
        b[k] = b[k - 1] - h * turn
    return {"d": d, "alpha": a, "beta": b}


def main(path: str) -> None:
    df = pl.read_parquet(path).select("episode", "t", "d", "alpha", "beta", "v", "omega")
    seg, _ = segments_from_frame(df, ["t", "d", "alpha", "beta", "v", "omega"])
    dt = np.diff(seg.data["t"], axis=0, append=np.nan)
    mask = seg.valid()
    mask[0] = False
    for exact in (True, False):
        sim = integrate(seg, dt, exact)
        rho = {c: regression_metrics(seg.data[c][mask], sim[c][mask])["spearman"] for c in sim}
        label = "exact unicycle      " if exact else "without v sin(a)/d  "
        print(label + "  ".join(f"{c} {r:.3f}" for c, r in rho.items()), f"({int(mask.sum())} samples, {seg.n} segments)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/tmp/check.parquet")
