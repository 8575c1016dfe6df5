"""Coarse coding of laser scans into sector averages (the paper's u1..u11).

The paper reduces each 682-beam Hokuyo scan to 11 inputs by averaging 62
consecutive readings per 22-degree sector. Beam 0 is the rightmost
(clockwise-most) beam (docs/conventions.md), so ``u1`` is the rightmost
sector and ``u11`` the leftmost.
"""

from __future__ import annotations

import numpy as np

from plugins.laser.batch import as_scan_batch


def coarse_code(ranges: np.ndarray, sectors: int = 11, range_max: float = 4.0) -> np.ndarray:
    """Average consecutive beams into ``sectors`` equal blocks.

    Parameters
    ----------
    ranges : np.ndarray, shape (n, beams) or (beams,)
        Laser ranges in metres, beam 0 the rightmost. No-return beams
        (``+inf``, REP 117) and NaN count as ``range_max``; readings beyond
        ``range_max`` are clipped to it, so that a sector that sees nothing
        reads ``range_max`` rather than infinity.
    sectors : int
        Number of sectors; ``beams`` must be divisible by it (682 / 11 = 62).
    range_max : float
        Maximum range of the sensor in metres.

    Returns
    -------
    np.ndarray, shape (n, sectors) or (sectors,), float64
        Column ``k`` is the mean of beams ``k*b .. (k+1)*b - 1`` with
        ``b = beams // sectors``; column 0 is ``u1``, the rightmost sector.

    Raises
    ------
    ValueError
        If ``sectors`` is not positive, ``range_max`` is not positive, or the
        beam count is not divisible by ``sectors``.
    """
    if sectors < 1:
        raise ValueError(f"sectors must be a positive integer. Got {sectors}")
    if not range_max > 0:
        raise ValueError(f"range_max must be > 0. Got {range_max}")
    arr, single = as_scan_batch(ranges)
    n, beams = arr.shape
    if beams % sectors:
        raise ValueError(
            f"{beams} beams cannot be split into {sectors} equal sectors "
            f"({beams} is not divisible by {sectors})"
        )
    clean = np.where(np.isnan(arr), range_max, np.minimum(arr, range_max))  # (n, beams)
    out = clean.reshape(n, sectors, beams // sectors).mean(axis=2)  # (n, sectors)
    return out[0] if single else out
