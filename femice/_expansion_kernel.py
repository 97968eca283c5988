"""Which particles froze with a water path to the open top (compiled with numba).

:func:`femice.expansion.expansion` calls :func:`open_at_freeze` once after the run.  Kept
apart so that numba is imported (and the kernel compiled, or loaded from its cache) only
when ``model.expansion`` is on.  The rule is in :mod:`femice.expansion`; this is its loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["open_at_freeze"]


@njit(cache=True)
def _find(parent, i):  # pragma: no cover - compiled
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:   # path compression
        parent[i], i = root, parent[i]
    return root


@njit(cache=True)
def open_at_freeze(order, group_start, indptr, indices, is_top):  # pragma: no cover - compiled
    """For each particle, whether its water reached the open top when it froze.

    Time runs backwards: the particles are added to a union-find in decreasing freeze
    time, a group of equal freeze times at once, joined to their neighbours added before
    (water then).  A particle of the group is open when its set holds a top particle
    that froze strictly later (it was still water, the surface still open there).

    Parameters
    ----------
    order : (n,) int64
        Particles by decreasing freeze time (those still water first).
    group_start : (g + 1,) int64
        Where each group of equal freeze times starts in ``order``; the last entry is n.
    indptr, indices :
        The neighbour graph (CSR).
    is_top : (n,) bool
        Particles at the open top.

    Returns
    -------
    (n,) bool
    """
    n = len(is_top)
    parent = np.arange(n)
    reach = np.zeros(n, dtype=np.bool_)   # per root: holds a later top particle
    added = np.zeros(n, dtype=np.bool_)
    out = np.zeros(n, dtype=np.bool_)
    for g in range(len(group_start) - 1):
        a, b = group_start[g], group_start[g + 1]
        for q in range(a, b):
            added[order[q]] = True
        for q in range(a, b):
            i = order[q]
            for p in range(indptr[i], indptr[i + 1]):
                j = indices[p]
                if added[j]:
                    ri, rj = _find(parent, i), _find(parent, j)
                    if ri != rj:
                        parent[rj] = ri
                        reach[ri] = reach[ri] or reach[rj]
        for q in range(a, b):
            i = order[q]
            out[i] = reach[_find(parent, i)]
        for q in range(a, b):
            i = order[q]
            if is_top[i]:
                reach[_find(parent, i)] = True
    return out
