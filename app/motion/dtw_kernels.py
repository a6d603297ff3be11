"""Numba kernels of the SSD (paper eq. 3-5): local costs, the accumulated-cost recurrence,
the backtrack, two product micro-kernels and the one-call kernels of a single pair.

Products: ``_gram_rows`` (4 x 4 register blocks over rows of both fragments; the K-NN
search's) and ``_gram_cols`` (three rows at a time against the transposed second fragment,
summed in BLAS order; the single pair's). One pair in one call: ``_pair_ssd``,
``_pair_path`` and ``_pair_costs`` (centring by ``_centre_pair_t``); the tests' reference
for them is numpy centring with ``_gram_rows`` and ``_accumulate_rows``.

These kernels assume clean arrays: C-contiguous, finite float64, matching widths. The
public functions that validate their input and call them are in `app.motion.dtw`
(``local_costs``, ``ssd``, ``ssd_path``, ``ssd_matrix``) and `app.motion.dtw_neighbours`
(``ssd_neighbours``); the module notes of `app.motion.dtw` say what was measured and why the
kernels look the way they do.

The recurrence ``A(p, q) = d(p, q) + min(A(p-1, q), A(p-1, q-1), A(p, q-1))`` is latency
bound along a row (each cell waits for its left neighbour). The kernels therefore advance
four rows at once, skewed by one column each, so four independent chains are in flight;
rows are 1-D contiguous views (2-D slicing inside the loops defeats vectorisation).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _costs_row(g, s, sy, out):  # pragma: no cover - compiled
    """out[q] = max(s + sy[q] - 2 g[q], 0); ``out`` may be ``g``."""
    for q in range(g.shape[0]):
        c = s + sy[q] - 2.0 * g[q]
        out[q] = c if c > 0.0 else 0.0


@njit(cache=True, nogil=True)
def _costs_all(G, sx, sy):  # pragma: no cover - compiled
    """``_costs_row`` on every row of G, in place."""
    for p in range(G.shape[0]):
        _costs_row(G[p], sx[p], sy, G[p])


@njit(cache=True, nogil=True)
def _first_row(g, s, sy):  # pragma: no cover - compiled
    """Row 0 of A from its products ``g`` (in place): only steps in q are possible (eq. 4-5)."""
    acc = 0.0
    for q in range(g.shape[0]):
        c = s + sy[q] - 2.0 * g[q]
        acc += c if c > 0.0 else 0.0
        g[q] = acc


@njit(cache=True, nogil=True)
def _one_row(prev, g, s, sy):  # pragma: no cover - compiled
    """Turn the products in ``g`` (row norm ``s``) into A given the finished row ``prev``."""
    c = s + sy[0] - 2.0 * g[0]
    left = (c if c > 0.0 else 0.0) + prev[0]
    g[0] = left
    for q in range(1, g.shape[0]):
        c = s + sy[q] - 2.0 * g[q]
        c = c if c > 0.0 else 0.0
        a = prev[q]
        b = prev[q - 1]
        m = a if a < b else b
        m = m if m < left else left
        left = m + c
        g[q] = left


@njit(cache=True, nogil=True)
def _four_rows(r0, r1, r2, r3, r4, s1, s2, s3, s4, sy):  # pragma: no cover - compiled
    """Like ``_one_row`` for rows r1..r4 (products, row norms s1..s4) below the finished r0.

    Row ``k`` works on column ``step - k + 1``, so the four left-neighbour chains are
    independent within one step; each row's left neighbour stays in a register and the
    local cost is formed from the product in the same pass (measured 1.45x faster than a
    separate cost pass). Written out by hand: a branch-free steady-state loop with every
    neighbour in registers measured no faster.
    """
    Tj = r0.shape[0]
    c = s1 + sy[0] - 2.0 * r1[0]
    l1 = (c if c > 0.0 else 0.0) + r0[0]
    r1[0] = l1
    c = s2 + sy[0] - 2.0 * r2[0]
    l2 = (c if c > 0.0 else 0.0) + l1
    r2[0] = l2
    c = s3 + sy[0] - 2.0 * r3[0]
    l3 = (c if c > 0.0 else 0.0) + l2
    r3[0] = l3
    c = s4 + sy[0] - 2.0 * r4[0]
    l4 = (c if c > 0.0 else 0.0) + l3
    r4[0] = l4
    for step in range(1, Tj + 3):
        q = step
        if q < Tj:
            c = s1 + sy[q] - 2.0 * r1[q]
            c = c if c > 0.0 else 0.0
            a = r0[q]
            b = r0[q - 1]
            m = a if a < b else b
            m = m if m < l1 else l1
            l1 = m + c
            r1[q] = l1
        q = step - 1
        if q >= 1 and q < Tj:
            c = s2 + sy[q] - 2.0 * r2[q]
            c = c if c > 0.0 else 0.0
            a = r1[q]
            b = r1[q - 1]
            m = a if a < b else b
            m = m if m < l2 else l2
            l2 = m + c
            r2[q] = l2
        q = step - 2
        if q >= 1 and q < Tj:
            c = s3 + sy[q] - 2.0 * r3[q]
            c = c if c > 0.0 else 0.0
            a = r2[q]
            b = r2[q - 1]
            m = a if a < b else b
            m = m if m < l3 else l3
            l3 = m + c
            r3[q] = l3
        q = step - 3
        if q >= 1 and q < Tj:
            c = s4 + sy[q] - 2.0 * r4[q]
            c = c if c > 0.0 else 0.0
            a = r3[q]
            b = r3[q - 1]
            m = a if a < b else b
            m = m if m < l4 else l4
            l4 = m + c
            r4[q] = l4


@njit(cache=True, nogil=True)
def _accumulate_rows(G, p0, sx, sy):  # pragma: no cover - compiled
    """Rows p0.. of G (products on entry) into accumulated costs; row p0 - 1 is finished.

    Row ``p`` of G uses the squared norm ``sx[p]``; with ``p0 == 0`` row 0 is the first
    row of the table.
    """
    Ti = G.shape[0]
    p = p0
    if p == 0:
        _first_row(G[0], sx[0], sy)
        p = 1
    while p + 4 <= Ti:
        _four_rows(G[p - 1], G[p], G[p + 1], G[p + 2], G[p + 3],
                   sx[p], sx[p + 1], sx[p + 2], sx[p + 3], sy)
        p += 4
    while p < Ti:
        _one_row(G[p - 1], G[p], sx[p], sy)
        p += 1


@njit(cache=True, nogil=True)
def _backtrack(A):  # pragma: no cover - compiled
    """Optimal path through accumulated costs A, from (0, 0) to (Ti-1, Tj-1).

    On ties the diagonal step wins, then the step in p, then the step in q.
    """
    Ti, Tj = A.shape
    out = np.empty((Ti + Tj - 1, 2), dtype=np.int64)
    p = Ti - 1
    q = Tj - 1
    n = 0
    out[n, 0] = p
    out[n, 1] = q
    while p > 0 or q > 0:
        if p == 0:
            q -= 1
        elif q == 0:
            p -= 1
        else:
            diag = A[p - 1, q - 1]
            up = A[p - 1, q]
            left = A[p, q - 1]
            if diag <= up and diag <= left:
                p -= 1
                q -= 1
            elif up <= left:
                p -= 1
            else:
                q -= 1
        n += 1
        out[n, 0] = p
        out[n, 1] = q
    return out[: n + 1][::-1].copy()


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _gram_rows(X, xr, n, Y, yr, m, out):  # pragma: no cover - compiled
    """out[k, q] = X[xr + k] . Y[yr + q] for k < n, q < m.

    A 4 x 4 register-blocked micro-kernel (16 accumulators; the sums over the columns
    vectorise), then single rows and columns for the remainders. Single threaded, with no
    BLAS call, so it behaves the same on a loaded machine and inside a parallel region.
    """
    D = X.shape[1]
    k = 0
    while k + 4 <= n:
        x0 = X[xr + k]
        x1 = X[xr + k + 1]
        x2 = X[xr + k + 2]
        x3 = X[xr + k + 3]
        q = 0
        while q + 4 <= m:
            y0 = Y[yr + q]
            y1 = Y[yr + q + 1]
            y2 = Y[yr + q + 2]
            y3 = Y[yr + q + 3]
            s00 = s01 = s02 = s03 = 0.0
            s10 = s11 = s12 = s13 = 0.0
            s20 = s21 = s22 = s23 = 0.0
            s30 = s31 = s32 = s33 = 0.0
            for d in range(D):
                a0 = x0[d]
                a1 = x1[d]
                a2 = x2[d]
                a3 = x3[d]
                b0 = y0[d]
                b1 = y1[d]
                b2 = y2[d]
                b3 = y3[d]
                s00 += a0 * b0
                s01 += a0 * b1
                s02 += a0 * b2
                s03 += a0 * b3
                s10 += a1 * b0
                s11 += a1 * b1
                s12 += a1 * b2
                s13 += a1 * b3
                s20 += a2 * b0
                s21 += a2 * b1
                s22 += a2 * b2
                s23 += a2 * b3
                s30 += a3 * b0
                s31 += a3 * b1
                s32 += a3 * b2
                s33 += a3 * b3
            o = out[k]
            o[q] = s00
            o[q + 1] = s01
            o[q + 2] = s02
            o[q + 3] = s03
            o = out[k + 1]
            o[q] = s10
            o[q + 1] = s11
            o[q + 2] = s12
            o[q + 3] = s13
            o = out[k + 2]
            o[q] = s20
            o[q + 1] = s21
            o[q + 2] = s22
            o[q + 3] = s23
            o = out[k + 3]
            o[q] = s30
            o[q + 1] = s31
            o[q + 2] = s32
            o[q + 3] = s33
            q += 4
        while q < m:
            y0 = Y[yr + q]
            s00 = s10 = s20 = s30 = 0.0
            for d in range(D):
                b0 = y0[d]
                s00 += x0[d] * b0
                s10 += x1[d] * b0
                s20 += x2[d] * b0
                s30 += x3[d] * b0
            out[k, q] = s00
            out[k + 1, q] = s10
            out[k + 2, q] = s20
            out[k + 3, q] = s30
            q += 1
        k += 4
    while k < n:
        x0 = X[xr + k]
        o = out[k]
        for q in range(m):
            y0 = Y[yr + q]
            s00 = 0.0
            for d in range(D):
                s00 += x0[d] * y0[d]
            o[q] = s00
        k += 1


@njit(cache=True, nogil=True, fastmath={"contract"})
def _gram_cols(X, Yt, out):  # pragma: no cover - compiled
    """out[p, q] = sum_d X[p, d] Yt[d, q] for every p, q (``Yt`` is the transposed second factor).

    Three rows of ``out`` at a time, four columns of ``X`` per sweep along a row: the inner
    loop runs along contiguous rows of ``Yt`` and ``out`` and vectorises, and every product
    is summed in ascending ``d`` with one fused multiply-add per term, the order of a BLAS
    dot product (measured bit-identical to OpenBLAS). Measured 1.3-1.5x the rate of
    ``_gram_rows``; two or four rows at a time, or eight columns per sweep, were slower.
    """
    Ti, D = X.shape
    Tj = Yt.shape[1]
    p = 0
    while p + 3 <= Ti:
        o0 = out[p]
        o1 = out[p + 1]
        o2 = out[p + 2]
        x0 = X[p]
        x1 = X[p + 1]
        x2 = X[p + 2]
        for q in range(Tj):
            o0[q] = 0.0
            o1[q] = 0.0
            o2[q] = 0.0
        d = 0
        while d + 4 <= D:
            a0 = x0[d]
            a1 = x0[d + 1]
            a2 = x0[d + 2]
            a3 = x0[d + 3]
            b0 = x1[d]
            b1 = x1[d + 1]
            b2 = x1[d + 2]
            b3 = x1[d + 3]
            c0 = x2[d]
            c1 = x2[d + 1]
            c2 = x2[d + 2]
            c3 = x2[d + 3]
            y0 = Yt[d]
            y1 = Yt[d + 1]
            y2 = Yt[d + 2]
            y3 = Yt[d + 3]
            for q in range(Tj):
                v0 = y0[q]
                v1 = y1[q]
                v2 = y2[q]
                v3 = y3[q]
                o0[q] = o0[q] + a0 * v0 + a1 * v1 + a2 * v2 + a3 * v3
                o1[q] = o1[q] + b0 * v0 + b1 * v1 + b2 * v2 + b3 * v3
                o2[q] = o2[q] + c0 * v0 + c1 * v1 + c2 * v2 + c3 * v3
            d += 4
        while d < D:
            a0 = x0[d]
            b0 = x1[d]
            c0 = x2[d]
            y0 = Yt[d]
            for q in range(Tj):
                v0 = y0[q]
                o0[q] = o0[q] + a0 * v0
                o1[q] = o1[q] + b0 * v0
                o2[q] = o2[q] + c0 * v0
            d += 1
        p += 3
    while p < Ti:
        o0 = out[p]
        x0 = X[p]
        for q in range(Tj):
            o0[q] = 0.0
        for d in range(D):
            a0 = x0[d]
            y0 = Yt[d]
            for q in range(Tj):
                o0[q] = o0[q] + a0 * y0[q]
        p += 1


@njit(cache=True, nogil=True)
def _centre_pair_t(X, Y):  # pragma: no cover - compiled
    """X and Y minus their common mean, the second one transposed, and their row norms.

    Returns ``Xc`` (Ti, D), ``Yt`` (D, Tj), ``sx``, ``sy`` and ``sum(sx) + sum(sy)`` (not
    finite iff an input value is not finite or too large to square).
    """
    Ti, D = X.shape
    Tj = Y.shape[0]
    mean = np.zeros(D)
    for p in range(Ti):
        for d in range(D):
            mean[d] += X[p, d]
    for q in range(Tj):
        for d in range(D):
            mean[d] += Y[q, d]
    mean /= Ti + Tj
    Xc = np.empty((Ti, D))
    Yt = np.empty((D, Tj))
    sx = np.empty(Ti)
    sy = np.empty(Tj)
    total = 0.0
    for p in range(Ti):
        s = 0.0
        for d in range(D):
            v = X[p, d] - mean[d]
            Xc[p, d] = v
            s += v * v
        sx[p] = s
        total += s
    for q in range(Tj):
        s = 0.0
        for d in range(D):
            v = Y[q, d] - mean[d]
            Yt[d, q] = v
            s += v * v
        sy[q] = s
        total += s
    return Xc, Yt, sx, sy, total


@njit(cache=True, nogil=True)
def _pair_accumulated(X, Y):  # pragma: no cover - compiled
    """Accumulated-cost table A (Ti, Tj) of two raw fragments in one call, and the norm check.

    Centres both on their common mean, forms the products with ``_gram_cols`` and runs the
    four-row recurrence over them. Returns ``(A, total)`` with ``total`` as in
    ``_centre_pair_t`` (the caller raises if it is not finite).
    """
    Xc, Yt, sx, sy, total = _centre_pair_t(X, Y)
    A = np.empty((X.shape[0], Y.shape[0]))
    _gram_cols(Xc, Yt, A)
    _accumulate_rows(A, 0, sx, sy)
    return A, total


@njit(cache=True, nogil=True)
def _pair_ssd(X, Y):  # pragma: no cover - compiled
    """Raw SSD of two fragments and the norm check: ``(A[-1, -1], total)``."""
    A, total = _pair_accumulated(X, Y)
    return A[A.shape[0] - 1, A.shape[1] - 1], total


@njit(cache=True, nogil=True)
def _pair_path(X, Y):  # pragma: no cover - compiled
    """Raw SSD, the optimal path (``_backtrack``) and the norm check, in one call."""
    A, total = _pair_accumulated(X, Y)
    return A[A.shape[0] - 1, A.shape[1] - 1], _backtrack(A), total


@njit(cache=True, nogil=True)
def _pair_costs(X, Y):  # pragma: no cover - compiled
    """Local costs ``max(sx[p] + sy[q] - 2 Xc[p] . Yc[q], 0)`` of two fragments, the norm check."""
    Xc, Yt, sx, sy, total = _centre_pair_t(X, Y)
    C = np.empty((X.shape[0], Y.shape[0]))
    _gram_cols(Xc, Yt, C)
    _costs_all(C, sx, sy)
    return C, total
