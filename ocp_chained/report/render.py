"""Dense lines thinned to what the pixels of a report figure can show."""
from __future__ import annotations

import numpy as np

__all__ = ["thin"]


def thin(t, y, pixels):
    """``(t, y)`` thinned where it has more than ``4 pixels`` points: in each of ``pixels``
    equal bins of ``t`` only the first, the smallest, the largest and the last value stay
    (in time order), so a line through them covers the same pixels as through all points."""
    t, y = np.asarray(t), np.asarray(y)
    if t.size <= 4 * pixels:
        return t, y
    edges = np.linspace(t[0], t[-1], pixels + 1)
    bins = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, pixels - 1)
    keep = np.zeros(t.size, bool)
    starts = np.flatnonzero(np.r_[True, np.diff(bins) != 0])
    stops = np.r_[starts[1:], t.size]
    finite = np.where(np.isfinite(y), y, 0.0)
    for a, b in zip(starts, stops):
        seg = finite[a:b]
        keep[[a, b - 1, a + int(np.argmin(seg)), a + int(np.argmax(seg))]] = True
    return t[keep], y[keep]
