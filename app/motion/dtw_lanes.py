"""All-pairs SSD (paper eq. 3-5) four pairs at a time: the operands and numba kernels of
`app.motion.dtw.ssd_matrix`.

The fragments are sorted by length and taken in groups of four ("lanes"). The frames of a
group are interleaved, frame ``q`` of lane ``k`` being row ``4 q + k`` of the group's
block (frames past a shorter lane's end are zero), so one product of a fragment's frames
with a group's block holds the four pairs' products side by side, and one row of the
accumulated-cost table holds the four tables' rows interleaved. The recurrence
``A(p, q) = d(p, q) + min(A(p-1, q), A(p-1, q-1), A(p, q-1))`` then runs on four pairs at
once, one SIMD lane each, with the operations of the one-pair kernels in the same order,
so every lane's value equals the one-pair kernel's on the same products bit for bit.
Cells past a lane's own end never feed the cells before it (every step moves forward), so
the zero padding changes nothing; each lane's SSD is read at its own last column. In
each pair the earlier position (the shorter fragment) gives the table's rows.

The loop indices are unsigned: with signed ones numba's negative-index handling kept LLVM
from vectorising the loop (measured 1.2 ns per cell scalar, 0.42 ns vectorised).
"""

from __future__ import annotations

import numpy as np
from numba import njit, uint64

#: Pairs per group of interleaved fragments (one float64 AVX2 register).
LANES = 4


def sorted_operands(lengths: np.ndarray, offsets: np.ndarray, X: np.ndarray, sq: np.ndarray):
    """The stacked frames in order of length, and their groups of four interleaved.

    Returns ``order`` (fragment at each sorted position), ``Ls`` and ``so`` (lengths and
    row offsets by position), ``Xs`` and ``sqs`` (frames and squared norms by position),
    ``Yi`` and ``syi`` (every group's interleaved block, one after another) and ``goff``
    (``G + 1`` row offsets of the groups in ``Yi``).
    """
    N = len(lengths)
    order = np.argsort(lengths, kind="stable")
    Ls = lengths[order]
    so = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(Ls, out=so[1:])
    idx = np.concatenate([np.arange(offsets[k], offsets[k + 1]) for k in order])
    Xs = np.ascontiguousarray(X[idx])
    sqs = np.ascontiguousarray(sq[idx])
    n_groups = -(-N // LANES)
    widths = np.array([LANES * Ls[LANES * g : LANES * g + LANES].max() for g in range(n_groups)])
    goff = np.zeros(n_groups + 1, dtype=np.int64)
    np.cumsum(widths, out=goff[1:])
    Yi = np.zeros((int(goff[-1]), X.shape[1]))
    syi = np.zeros(int(goff[-1]))
    for b in range(N):
        g, k = divmod(b, LANES)
        rows = slice(int(goff[g]) + k, int(goff[g]) + k + LANES * int(Ls[b]), LANES)
        Yi[rows] = Xs[so[b] : so[b + 1]]
        syi[rows] = sqs[so[b] : so[b + 1]]
    return order, Ls, so, Xs, sqs, Yi, syi, goff


@njit(cache=True, nogil=True)
def _lanes_rows(T, sx, ox, sy, oy):  # pragma: no cover - compiled
    """Accumulated costs of four interleaved pairs in place over the C-contiguous T (Ta, W).

    On entry T holds the products of a fragment's frames with a group's interleaved block;
    ``sx[ox + p]`` and ``sy[oy + m]`` are their squared norms. Lane ``k``'s cell (p, q) is
    ``T[p, 4 q + k]``. Whole arrays, unsigned indices: with slices, signed indices or a
    table inside a wider product the compiler kept the loop scalar (1.2-1.4 ns per cell
    against 0.42).
    """
    Ta, W = T.shape
    four = uint64(LANES)
    zero = uint64(0)
    end = uint64(W)
    o = uint64(oy)
    g = T[0]
    s = sx[ox]
    for m in range(zero, four):
        v = s + sy[o + m] - 2.0 * g[m]
        g[m] = v if v > 0.0 else 0.0
    for m in range(four, end):
        v = s + sy[o + m] - 2.0 * g[m]
        g[m] = (v if v > 0.0 else 0.0) + g[m - four]
    for p in range(1, Ta):
        prev = T[p - 1]
        g = T[p]
        s = sx[ox + p]
        for m in range(zero, four):
            v = s + sy[o + m] - 2.0 * g[m]
            g[m] = (v if v > 0.0 else 0.0) + prev[m]
        for m in range(four, end):
            v = s + sy[o + m] - 2.0 * g[m]
            v = v if v > 0.0 else 0.0
            a = prev[m]
            b = prev[m - four]
            a = a if a < b else b
            b = g[m - four]
            a = a if a < b else b
            g[m] = a + v


@njit(cache=True, nogil=True)
def _lanes_pair(T, sqs, so, syi, goff, Ls, a, g, order, out):  # pragma: no cover - compiled
    """Raw SSD of position ``a`` against the members ``b > a`` of group ``g`` into ``out``.

    ``T`` (Ls[a], group width) holds the product of position a's frames with the group's
    interleaved block (one BLAS call by the caller). Each result goes to ``out[i, j]``
    with ``i < j`` the two fragments' own indices (``order`` maps positions to fragments).
    """
    N = Ls.shape[0]
    Ta = Ls[a]
    _lanes_rows(T, sqs, so[a], syi, goff[g])
    for k in range(LANES):
        b = LANES * g + k
        if b > a and b < N:
            v = T[Ta - 1, LANES * (Ls[b] - 1) + k]
            i = order[a]
            j = order[b]
            if i < j:
                out[i, j] = v
            else:
                out[j, i] = v
