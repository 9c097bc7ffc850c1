"""Compiled kernels of the pivot estimate (:func:`pipeline.process.estimate_pivot_vector`).

The estimate is a least-squares problem over a bout's turning stance samples, refitted
on the best-explained samples a few times; in numpy each pass built ``(m, 3, 3)``
arrays, took per-run means with ``reduceat`` and indexed the kept rows, which cost about
2 ms per bout, more than the rest of the pivot-aware bout. These kernels do the same
arithmetic sample by sample in one pass each: the Savitzky-Golay filter at the samples
that need it (``scipy.ndimage.convolve1d(x, k, mode="nearest")`` elsewhere), the design
rows in each stance run's frame, the centred normal equations over the kept samples, and
the residuals. ``tests/test_pivot_radius.py`` checks them against the numpy expressions.
"""

from __future__ import annotations

import numba
import numpy as np

from .quaternion import rotate1

__all__ = [
    "filtered_at",
    "pivot_design",
    "pivot_normal",
    "pivot_residuals",
    "pivot_solve",
    "quantile_linear",
]


@numba.njit(cache=True)
def filtered_at(x, kernel, at):
    """``(len(at), 3)``: ``convolve1d(x, kernel, axis=0, mode="nearest")[at]`` for an
    ``(n, 3)`` ``x`` and an odd-length ``kernel``, computed at the rows ``at`` only."""
    n = x.shape[0]
    m = kernel.shape[0]
    h = m // 2
    out = np.zeros((at.shape[0], 3))
    for r in range(at.shape[0]):
        i = at[r]
        for j in range(m):
            k = i + h - j
            if k < 0:
                k = 0
            elif k >= n:
                k = n - 1
            c = kernel[j]
            out[r, 0] += c * x[k, 0]
            out[r, 1] += c * x[k, 1]
            out[r, 2] += c * x[k, 2]
    return out


@numba.njit(cache=True)
def pivot_design(w, alpha, q, acc):
    """The model ``f = A r + g`` of each sample in its stance run's frame: ``A`` is
    ``[alpha]x + [w]x [w]x`` with its columns rotated by ``q`` (``(m, 3, 3)``), ``f`` the
    specific force rotated by ``q`` (``(m, 3)``)."""
    m = w.shape[0]
    a = np.empty((m, 3, 3))
    f = np.empty((m, 3))
    c = np.empty((3, 3))
    for i in range(m):
        wx, wy, wz = w[i, 0], w[i, 1], w[i, 2]
        ax, ay, az = alpha[i, 0], alpha[i, 1], alpha[i, 2]
        # [alpha]x + [w]x^2, [w]x^2 = w w^T - |w|^2 I
        ww = wx * wx + wy * wy + wz * wz
        c[0, 0] = wx * wx - ww
        c[0, 1] = -az + wx * wy
        c[0, 2] = ay + wx * wz
        c[1, 0] = az + wy * wx
        c[1, 1] = wy * wy - ww
        c[1, 2] = -ax + wy * wz
        c[2, 0] = -ay + wz * wx
        c[2, 1] = ax + wz * wy
        c[2, 2] = wz * wz - ww
        q0, q1, q2, q3 = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        for j in range(3):
            x, y, z = rotate1(q0, q1, q2, q3, c[0, j], c[1, j], c[2, j])
            a[i, 0, j] = x
            a[i, 1, j] = y
            a[i, 2, j] = z
        x, y, z = rotate1(q0, q1, q2, q3, acc[i, 0], acc[i, 1], acc[i, 2])
        f[i, 0] = x
        f[i, 1] = y
        f[i, 2] = z
    return a, f


@numba.njit(cache=True)
def pivot_normal(a, f, seg, n_seg, keep):
    """The normal equations ``(A^T A, A^T b)`` over the kept samples, each run's rows
    centred on the run's mean over its kept samples (the run's gravity removed), and those
    means ``(n_seg, 3, 3)``, ``(n_seg, 3)``. ``seg`` numbers each sample's run from 0;
    ``keep`` is 0 or 1. A run with nothing kept has mean 0."""
    m = a.shape[0]
    ma = np.zeros((n_seg, 3, 3))
    mf = np.zeros((n_seg, 3))
    cnt = np.zeros(n_seg)
    for i in range(m):
        if keep[i] > 0:
            s = seg[i]
            cnt[s] += 1.0
            for r in range(3):
                mf[s, r] += f[i, r]
                for c in range(3):
                    ma[s, r, c] += a[i, r, c]
    for s in range(n_seg):
        d = max(cnt[s], 1.0)
        for r in range(3):
            mf[s, r] /= d
            for c in range(3):
                ma[s, r, c] /= d
    ata = np.zeros((3, 3))
    atb = np.zeros(3)
    ac = np.empty((3, 3))
    for i in range(m):
        if keep[i] > 0:
            s = seg[i]
            for r in range(3):
                for c in range(3):
                    ac[r, c] = a[i, r, c] - ma[s, r, c]
            for r in range(3):
                fr = f[i, r] - mf[s, r]
                for c in range(3):
                    atb[c] += ac[r, c] * fr
                    for k in range(3):
                        ata[c, k] += ac[r, c] * ac[r, k]
    return ata, atb, ma, mf


@numba.njit(cache=True)
def pivot_residuals(a, f, seg, ma, mf, r):
    """``(m,)``: each sample's squared residual ``|(A - mean A) r - (f - mean f)|^2``."""
    m = a.shape[0]
    out = np.empty(m)
    for i in range(m):
        s = seg[i]
        t = 0.0
        for k in range(3):
            e = -(f[i, k] - mf[s, k])
            for c in range(3):
                e += (a[i, k, c] - ma[s, k, c]) * r[c]
            t += e * e
        out[i] = t
    return out


@numba.njit(cache=True)
def quantile_linear(x, q):
    """``np.quantile(x, q)`` (the default ``"linear"`` method) of a non-empty 1-D array,
    the same float (nan where ``x`` holds one): the ``q``-quantile lies at ``(n - 1) q``
    between the two order statistics around it, interpolated as numpy's ``_lerp`` does
    (from the upper one where the fraction is at least 0.5, so that the result is
    monotonic and exact at the ends). The trimmed fit takes it four times per bout, where
    numpy's general routine costs several times more."""
    s = np.sort(x)
    n = s.shape[0]
    if np.isnan(s[n - 1]):
        return np.nan
    pos = (n - 1) * q
    k = int(np.floor(pos))
    if k + 1 >= n:
        return s[n - 1]
    lo, hi = s[k], s[k + 1]
    t = pos - k
    d = hi - lo
    return hi - d * (1.0 - t) if t >= 0.5 else lo + d * t


@numba.njit(cache=True)
def pivot_solve(a, f, seg, n_seg, passes, keep_fraction, rcond, r_max):
    """The trimmed least-squares vector ``r`` of ``f = A r + g_run`` (one gravity per run).

    ``passes + 1`` fits, each on the samples whose squared residual under the previous
    fit is at most its ``keep_fraction`` quantile (all samples at first); in each, the
    eigen-directions of ``A^T A`` under ``rcond`` (in singular values) of the largest are
    left at 0 (the minimum-norm solution), and while ``|r| > r_max`` the least-excited
    direction still used is dropped too, down to the best-excited one."""
    m = a.shape[0]
    keep = np.ones(m)
    r = np.zeros(3)
    for _ in range(passes + 1):
        ata, atb, ma, mf = pivot_normal(a, f, seg, n_seg, keep)
        lam, vec = np.linalg.eigh(ata)  # ascending
        proj = vec.T @ atb
        ok = lam > (rcond * rcond) * lam[2]
        while True:
            r = np.zeros(3)
            used = 0
            for j in range(3):
                if ok[j]:
                    used += 1
                    r += vec[:, j] * (proj[j] / lam[j])
            if used <= 1 or np.sqrt(np.sum(r * r)) <= r_max:
                break
            for j in range(3):
                if ok[j]:
                    ok[j] = False
                    break
        res = pivot_residuals(a, f, seg, ma, mf, r)
        cut = quantile_linear(res, keep_fraction)
        for i in range(m):
            keep[i] = 1.0 if res[i] <= cut else 0.0
    return r
