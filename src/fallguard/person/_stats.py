"""Small-sample statistics of the person stage, equal bit for bit to numpy's.

The candidate selection takes percentiles, means, covariances and medians of a few hundred
points many times per frame, where `numpy.percentile`, `numpy.cov` and `numpy.median`
spend more time handling their arguments than computing, and numpy's reductions over the
rows of an (N, 2) array run slowly. These do the same arithmetic in the same order for the
only cases used here (linear percentiles along the last axis, the mean and covariance of
(N, 2) points, medians of windows), so the crops, scores and keypoints of the stage do not
change (``tests/test_person_stats.py`` compares them with numpy's;
``fallguard bench person`` times the stage).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def percentiles(values: np.ndarray, q_pct: Sequence[float]) -> np.ndarray:
    """``numpy.percentile(values, q_pct, axis=-1)`` (method ``"linear"``) moved last.

    Parameters
    ----------
    values : (..., N) float, N >= 1, no NaN
    q_pct : Q percentiles in [0, 100]

    Returns
    -------
    (..., Q) float64 (float32 values give float64, as numpy's)
        Per row of ``values``, the percentiles in the order of ``q_pct``.
    """
    n = values.shape[-1]
    virtual = (n - 1) * np.true_divide(q_pct, 100)
    lower = np.floor(virtual)
    upper = lower + 1
    # At or past the last index numpy takes the last value (index -1) for both.
    last = virtual >= n - 1
    lower[last] = -1
    upper[last] = -1
    lo_i, hi_i = lower.astype(np.intp), upper.astype(np.intp)
    kth = np.unique(np.concatenate(([0, -1], lo_i, hi_i)))
    part = np.partition(values, kth, axis=-1)
    a, b = part[..., lo_i], part[..., hi_i]
    gamma = virtual - lo_i
    # numpy's `_lerp`: from the nearer end, so that gamma 0 and 1 give the values exactly.
    diff = b - a
    out: np.ndarray = np.add(a, diff * gamma)
    np.subtract(b, diff * (1 - gamma), out=out, where=gamma >= 0.5, casting="unsafe")
    return out


def mean_rows(points: np.ndarray) -> np.ndarray:
    """``points.mean(axis=0)`` of an (N, K) C-contiguous float64 array, N >= 1: (K,).

    numpy sums the rows one after the other (a reduction over the outer axis); so does
    the running sum here, in a fraction of the time for K = 2.
    """
    total: np.ndarray = np.add.accumulate(points, axis=0)[-1]
    mean: np.ndarray = total / points.shape[0]
    return mean


def covariance_2(points: np.ndarray) -> np.ndarray:
    """``numpy.cov(points.T)`` of (N, 2) C-contiguous float64 points, N >= 2: (2, 2) float64.

    numpy copies ``points.T`` keeping its layout (``order="K"``), so its mean over the
    points is `mean_rows`'s.
    """
    centred = points.T - mean_rows(points)[:, None]
    c: np.ndarray = np.dot(centred, centred.T.conj())
    c *= np.true_divide(1, points.shape[0] - 1)
    return c


def medians(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per row, ``numpy.median`` of the valid entries; NaN for a row with none.

    Parameters
    ----------
    values : (K, M) float
    valid : (K, M) bool

    Returns
    -------
    (K,) of the dtype of ``values`` (numpy's mean of the two middle values, in that dtype)
    """
    k = valid.sum(axis=1)
    # Invalid entries sort last as +inf: the k valid ones are the first k of each row.
    s = np.sort(np.where(valid, values, np.inf), axis=1)
    rows = np.arange(len(values))
    hi = np.maximum(k // 2, 0)
    lo = np.maximum((k - 1) // 2, 0)
    pad = np.concatenate([s, np.full((len(values), 1), np.nan, s.dtype)], axis=1)
    a, b = pad[rows, np.where(k > 0, lo, -1)], pad[rows, np.where(k > 0, hi, -1)]
    two = np.asarray(2, s.dtype)
    out: np.ndarray = np.where(k % 2 == 1, a, (a + b) / two)
    return out
