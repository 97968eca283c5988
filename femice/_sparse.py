"""One helper for the CSR arrays femice walks by row (neighbour lists, sparse matrices)."""

from __future__ import annotations

import numpy as np

__all__ = ["csr_rows"]


def csr_rows(indptr: np.ndarray, idx: np.ndarray):
    """Positions in a CSR structure's ``indices``/``data`` of the rows ``idx``.

    Parameters
    ----------
    indptr : (n + 1,) int
        The CSR row pointer.
    idx : (m,) int
        Rows, in the order their entries are wanted.

    Returns
    -------
    owner : (k,) int64
        For each entry, its row's place in ``idx`` (0 .. m-1).
    pos : (k,) int64
        Its position in ``indices``/``data``, row by row in storage order.
    """
    start = indptr[idx]
    cnt = indptr[idx + 1] - start
    owner = np.repeat(np.arange(len(idx), dtype=np.int64), cnt)
    pos = np.arange(len(owner)) + np.repeat(start - (np.cumsum(cnt) - cnt), cnt)
    return owner, pos
