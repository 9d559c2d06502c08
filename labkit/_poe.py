"""The product-of-exponentials walk: the array kernels behind :mod:`labkit.chain`.

:func:`walk` multiplies ``T0 exp([S_i] th_i)`` joint by joint and collects the Jacobian
columns on the way; :func:`compose_space` is the space-form walk (pose and space Jacobian)
and :func:`pose` assembles ``(..., 4, 4)`` transforms. The inputs are trusted: ``S`` a
validated ``(6, n)`` float array of unit screw axes (:func:`labkit.chain.screw_list`),
``th`` ``(n,)`` or ``(N, n)`` joint values (:func:`labkit.chain.joint_angles`); call the
functions of :mod:`labkit.chain`, which validate, rather than these.

A batch ``(N, n)`` runs in batch-last layout (every matrix entry one contiguous ``(N,)``
row, the only Python loop over the n joints); a single configuration takes a small path
of its own, where the batch bookkeeping would cost more than the arithmetic.
"""

from __future__ import annotations

import numpy as np

from labkit.lie import skew_unchecked

__all__ = ["joint_constants", "walk", "pose", "compose_space"]


def joint_constants(S: np.ndarray):
    """Per-joint constants: ``K = [w]`` and ``K^2`` ``(n, 3, 3)``, and ``V = [v, Kv, K^2 v, w]`` ``(n, 3, 4)``.

    For a unit or zero ``w``, ``exp([S] t)`` has ``R = I + sin(t) K + (1 - cos t) K^2`` and
    ``p = t v + (1 - cos t) K v + (t - sin t) K^2 v``. Multiplying the running rotation by
    these constants once per joint (a BLAS call over the whole batch) gives every term
    needed for the next pose and the next Jacobian column.
    """
    w, v = S[:3].T, S[3:].T                                   # (n, 3)
    K = skew_unchecked(w)
    K2 = K @ K
    V = np.stack([v, (K @ v[..., None])[..., 0], (K2 @ v[..., None])[..., 0], w], axis=-1)
    return K, K2, V


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross carries per-call overhead that dominates for (N, 3) batches.
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def walk(S: np.ndarray, th: np.ndarray, R0: np.ndarray | None, p0: np.ndarray | None,
          order, want_jacobian: bool, consts=None):
    """Multiply ``T0 exp([S_i] th_i)`` for i in ``order``, returning ``(R, p, J)``.

    ``R0 = None`` means the identity (and ``p0 = None`` the origin); ``R0``/``p0`` are
    single ``(3, 3)``/``(3,)`` values. With ``want_jacobian`` column i of J is
    ``Ad_T S_i`` for the T accumulated *before* joint i: ``(R w_i, p x R w_i + R v_i)``.
    ``consts``: ``joint_constants(S)`` when already known. Shapes follow ``th``:
    ``(..., 3, 3)``, ``(..., 3)``, ``(..., 6, n)``.
    """
    K, K2, V = joint_constants(S) if consts is None else consts
    if th.ndim == 1:
        return _walk_one(K, K2, V, th, R0, p0, order, want_jacobian)
    batch, n = th.shape[:-1], th.shape[-1]
    R, p, J = _walk_batch(K, K2, V, th.reshape(-1, n), R0, p0, order, want_jacobian)
    R = np.moveaxis(R, -1, 0).reshape(batch + (3, 3))
    p = np.moveaxis(p, -1, 0).reshape(batch + (3,))
    if J is not None:
        J = np.moveaxis(J, -1, 0).reshape(batch + (6, n))
    return R, p, J


def _rotate_rows(R: np.ndarray, x) -> np.ndarray:
    """``R x`` in batch-last layout: ``R`` (3, 3, N), ``x`` (3,) constant or (3, N); zeros skipped."""
    out = np.zeros(R.shape[1:]) if np.ndim(x) == 1 else np.zeros_like(x)
    for j in range(3):
        if np.ndim(x) == 1 and x[j] == 0:
            continue
        out += R[:, j] * x[j]
    return out


def _walk_batch(K, K2, V, th, R0, p0, order, want_jacobian: bool):
    """``walk`` over ``th`` of shape (N, n), in batch-last layout.

    Every entry of R and p is a contiguous (N,) row, so each scalar formula is one
    vectorised multiply-add over the batch, and the entries that the joint's
    constant K, K^2 leave at zero (most of them for axis-aligned joints) are skipped.
    Returns R (3, 3, N), p (3, N), J (6, n, N) or None.
    """
    N = th.shape[0]
    t = np.ascontiguousarray(th.T)
    s, c1 = np.sin(t), 1 - np.cos(t)
    d = t - s
    R = np.empty((3, 3, N))
    R[...] = (np.eye(3) if R0 is None else R0)[..., None]
    p = np.zeros((3, N))
    if p0 is not None:
        p += np.asarray(p0)[:, None]
    J = np.empty((6, th.shape[1], N)) if want_jacobian else None
    for i in order:
        if want_jacobian:
            w = _rotate_rows(R, V[i, :, 3])
            J[:3, i] = w
            J[3, i] = p[1] * w[2] - p[2] * w[1]
            J[4, i] = p[2] * w[0] - p[0] * w[2]
            J[5, i] = p[0] * w[1] - p[1] * w[0]
            J[3:, i] += _rotate_rows(R, V[i, :, 0])
        # p <- p + R p_i,  p_i = t v + (1 - cos) K v + (t - sin) K^2 v
        p += _rotate_rows(R, t[i] * V[i, :, 0, None] + c1[i] * V[i, :, 1, None] + d[i] * V[i, :, 2, None])
        # R <- R (I + sin K + (1 - cos) K^2), one (j, b) entry of the bracket at a time
        R_next = R.copy()
        for j in range(3):
            for b in range(3):
                k, k2 = K[i, j, b], K2[i, j, b]
                if k == 0 and k2 == 0:
                    continue
                R_next[:, b] += R[:, j] * (k * s[i] + k2 * c1[i])
        R = R_next
    return R, p, J


def _walk_one(K, K2, V, th, R0, p0, order, want_jacobian: bool):
    """``walk`` for a single configuration: all joint motions at once, then n small products.

    The batch kernel's per-joint array bookkeeping costs more than the arithmetic
    for one pose; this path keeps single calls (grading, finite differences) cheap.
    """
    s, c1 = np.sin(th), 1 - np.cos(th)
    R_j = np.eye(3) + s[:, None, None] * K + c1[:, None, None] * K2
    p_j = th[:, None] * V[..., 0] + c1[:, None] * V[..., 1] + (th - s)[:, None] * V[..., 2]
    R = np.eye(3) if R0 is None else R0
    p = np.zeros(3) if p0 is None else p0
    J = np.empty((6, th.shape[0])) if want_jacobian else None
    for i in order:
        if want_jacobian:
            w = R @ V[i, :, 3]
            J[:3, i] = w
            J[3:, i] = _cross(p, w) + R @ V[i, :, 0]
        p = p + R @ p_j[i]
        R = R @ R_j[i]
    return R, p, J


def pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous transforms ``(..., 4, 4)`` from rotations ``(..., 3, 3)`` and positions ``(..., 3)``."""
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3], T[..., :3, 3], T[..., 3, 3] = R, p, 1.0
    return T


def compose_space(S: np.ndarray, th: np.ndarray, M: np.ndarray | None, want_jacobian: bool,
                   consts=None):
    """Walk the chain base to tip, returning ``(T, J_s)``; T is None when M is None."""
    R, p, J = walk(S, th, None, None, range(S.shape[1]), want_jacobian, consts)
    T = None if M is None else pose(R @ M[:3, :3], p + R @ M[:3, 3])
    return T, J
