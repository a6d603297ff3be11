"""Rotation conversions: Euler angles, matrices, quaternions and exponential maps.

Glossary and conventions (stated once, here)
--------------------------------------------
- ``R``: a (..., 3, 3) rotation matrix acting on column vectors, ``x_parent = R @ x_local``.
- ``q``: a (..., 4) unit quaternion ordered **(w, x, y, z)**; ``q`` and ``-q`` are the same
  rotation. Functions returning quaternions give the canonical one with ``w >= 0``
  unless stated otherwise.
- ``e``: a (..., 3) exponential map (rotation vector): unit axis times angle in radians.
  ``e`` and ``e + 2*pi*k*e/|e|`` are the same rotation; :func:`expmap_continuous` picks
  among them to keep a sequence continuous.
- Euler angles: (..., 3) angles for an ``order`` string of three distinct axes such as
  ``"ZXY"``, angle ``k`` going with axis ``order[k]``. The rotation is **intrinsic in the
  written order**, as BVH channel order means: ``R = R_axis1(a1) @ R_axis2(a2) @ R_axis3(a3)``
  (the first channel is outermost). Radians unless ``degrees=True``.
- Every function is batched over leading dimensions and returns float64 arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from app.motion.errors import ShapeError

__all__ = [
    "EULER_ORDERS",
    "check_order",
    "axis_angle_matrix",
    "euler_to_matrix",
    "matrix_to_euler",
    "euler_to_quat",
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_to_expmap",
    "expmap_to_quat",
    "expmap_to_matrix",
    "matrix_to_expmap",
    "euler_to_expmap",
    "expmap_to_euler",
    "expmap_continuous",
    "quat_continuous",
]

EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
_AXIS = {"X": 0, "Y": 1, "Z": 2}
# Below this value of cos(middle angle) a Tait-Bryan decomposition is treated as gimbal
# locked: the third angle is set to 0 and the first absorbs the rest of the rotation.
_GIMBAL_COS = 1e-10


def check_order(order: str) -> str:
    """Validate an Euler order such as ``"zxy"``; returns it upper-cased."""
    if not isinstance(order, str):
        raise ShapeError(f"Euler order must be a string, got {type(order).__name__}")
    up = order.upper()
    if up not in EULER_ORDERS:
        raise ShapeError(f"Euler order must be one of {EULER_ORDERS}, got {order!r}")
    return up


def _last_dim(x, n: int, what: str) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != n:
        raise ShapeError(f"{what} must have shape (..., {n}), got {arr.shape}")
    return arr


def _matrices(R) -> np.ndarray:
    arr = np.asarray(R, dtype=np.float64)
    if arr.ndim < 2 or arr.shape[-2:] != (3, 3):
        raise ShapeError(f"rotation matrices must have shape (..., 3, 3), got {arr.shape}")
    return arr


def axis_angle_matrix(axis: int, angle) -> np.ndarray:
    """Matrices (..., 3, 3) of rotations by ``angle`` (radians) about axis 0, 1 or 2."""
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    return R


def euler_to_matrix(angles, order: str, *, degrees: bool = False) -> np.ndarray:
    """Euler angles (..., 3) in ``order`` to matrices (..., 3, 3).

    ``R = R_order[0](angles[..., 0]) @ R_order[1](angles[..., 1]) @ R_order[2](angles[..., 2])``.
    """
    order = check_order(order)
    a = _last_dim(angles, 3, "Euler angles")
    if degrees:
        a = np.deg2rad(a)
    R = axis_angle_matrix(_AXIS[order[0]], a[..., 0])
    R = R @ axis_angle_matrix(_AXIS[order[1]], a[..., 1])
    return R @ axis_angle_matrix(_AXIS[order[2]], a[..., 2])


def matrix_to_euler(R, order: str, *, degrees: bool = False) -> np.ndarray:
    """Matrices (..., 3, 3) to Euler angles (..., 3) in ``order``.

    The first and third angles are in (-pi, pi], the middle one in [-pi/2, pi/2]. At
    gimbal lock (middle angle +-90 degrees) the third angle is 0.
    """
    order = check_order(order)
    R = _matrices(R)
    i, j, k = (_AXIS[c] for c in order)
    # sign of the permutation: +1 for cyclic orders (XYZ, YZX, ZXY)
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    sin_b = np.clip(s * R[..., i, k], -1.0, 1.0)
    cos_b = np.hypot(R[..., i, i], R[..., i, j])
    b = np.arctan2(sin_b, cos_b)  # well conditioned everywhere, also near +-90 degrees
    c = np.arctan2(-s * R[..., i, j], R[..., i, i])
    # at gimbal lock only a + c (or a - c) is defined: take c = 0
    c = np.where(cos_b < _GIMBAL_COS, 0.0, c)
    # Solve the first angle from what is left, M = R @ R_k(-c) @ R_j(-b) = R_i(a): near
    # gimbal lock this absorbs the error of c, so the angles reproduce R to rounding.
    M = R @ axis_angle_matrix(k, -c) @ axis_angle_matrix(j, -b)
    # R_i(a) e_j = cos(a) e_j + s sin(a) e_k
    a = np.arctan2(s * M[..., k, j], M[..., j, j])
    out = np.stack([a, b, c], axis=-1)
    return np.rad2deg(out) if degrees else out


def quat_multiply(q1, q2) -> np.ndarray:
    """Hamilton product ``q1 * q2`` (rotation ``q2`` first, then ``q1``), (..., 4)."""
    a = _last_dim(q1, 4, "quaternions")
    b = _last_dim(q2, 4, "quaternions")
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(q) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion), (..., 4)."""
    q = _last_dim(q, 4, "quaternions")
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q, *, canonical: bool = True) -> np.ndarray:
    """Unit quaternions (..., 4); with ``canonical`` the sign making ``w >= 0``."""
    q = _last_dim(q, 4, "quaternions")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0) or not np.all(np.isfinite(n)):
        raise ShapeError("quaternions must be finite and non-zero")
    q = q / n
    if canonical:
        q = np.where(q[..., :1] < 0, -q, q)
    return q


def euler_to_quat(angles, order: str, *, degrees: bool = False) -> np.ndarray:
    """Euler angles (..., 3) to canonical unit quaternions (..., 4)."""
    order = check_order(order)
    a = _last_dim(angles, 3, "Euler angles")
    if degrees:
        a = np.deg2rad(a)
    q = None
    for n, axis in enumerate(order):
        half = 0.5 * a[..., n]
        qa = np.zeros(a.shape[:-1] + (4,))
        qa[..., 0] = np.cos(half)
        qa[..., 1 + _AXIS[axis]] = np.sin(half)
        q = qa if q is None else quat_multiply(q, qa)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_matrix(q) -> np.ndarray:
    """Quaternions (..., 4) (normalised first) to matrices (..., 3, 3)."""
    q = quat_normalize(q, canonical=False)
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R) -> np.ndarray:
    """Matrices (..., 3, 3) to canonical unit quaternions (..., 4).

    Uses the numerically stable branch (largest of w, x, y, z) per matrix, so it is exact
    near 180 degrees as well as near the identity.
    """
    R = _matrices(R)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    cand = np.stack([tr, m00, m11, m22], axis=-1)
    best = np.argmax(cand, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # each branch computes all four components; select per element
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = np.sqrt(np.maximum(1.0 + tr, 0.0)) * 2  # 4w
        b0 = np.stack(
            [0.25 * s0, (R[..., 2, 1] - R[..., 1, 2]) / s0, (R[..., 0, 2] - R[..., 2, 0]) / s0,
             (R[..., 1, 0] - R[..., 0, 1]) / s0], axis=-1)
        s1 = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 0.0)) * 2  # 4x
        b1 = np.stack(
            [(R[..., 2, 1] - R[..., 1, 2]) / s1, 0.25 * s1, (R[..., 0, 1] + R[..., 1, 0]) / s1,
             (R[..., 0, 2] + R[..., 2, 0]) / s1], axis=-1)
        s2 = np.sqrt(np.maximum(1.0 + m11 - m00 - m22, 0.0)) * 2  # 4y
        b2 = np.stack(
            [(R[..., 0, 2] - R[..., 2, 0]) / s2, (R[..., 0, 1] + R[..., 1, 0]) / s2, 0.25 * s2,
             (R[..., 1, 2] + R[..., 2, 1]) / s2], axis=-1)
        s3 = np.sqrt(np.maximum(1.0 + m22 - m00 - m11, 0.0)) * 2  # 4z
        b3 = np.stack(
            [(R[..., 1, 0] - R[..., 0, 1]) / s3, (R[..., 0, 2] + R[..., 2, 0]) / s3,
             (R[..., 1, 2] + R[..., 2, 1]) / s3, 0.25 * s3], axis=-1)
    q = np.where((best == 0)[..., None], b0, 0.0)
    q = np.where((best == 1)[..., None], b1, q)
    q = np.where((best == 2)[..., None], b2, q)
    q = np.where((best == 3)[..., None], b3, q)
    if not np.all(np.isfinite(q)):
        raise ShapeError("rotation matrices must be finite")
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_expmap(q) -> np.ndarray:
    """Quaternions (..., 4) to exponential maps (..., 3).

    The sign of ``q`` is kept: a quaternion with ``w < 0`` gives an angle above pi, so a
    sign-continuous quaternion sequence maps to a continuous exponential-map sequence.
    Canonical input (``w >= 0``) gives angles in [0, pi].
    """
    q = quat_normalize(q, canonical=False)
    w = q[..., 0]
    v = q[..., 1:]
    sin_half = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(sin_half, w)
    # angle / sin(angle/2): smooth; its limit at sin_half -> 0 (w > 0) is 2 / w
    small = sin_half < 1e-8
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / sin_half)
    return v * scale[..., None]


def expmap_to_quat(e) -> np.ndarray:
    """Exponential maps (..., 3) to unit quaternions (..., 4) (``w`` may be negative)."""
    e = _last_dim(e, 3, "exponential maps")
    theta = np.linalg.norm(e, axis=-1)
    # sin(theta/2) / theta == 0.5 * sinc(theta / (2 pi)), exact and smooth at 0
    k = 0.5 * np.sinc(theta / (2.0 * np.pi))
    return np.concatenate([np.cos(0.5 * theta)[..., None], e * k[..., None]], axis=-1)


def expmap_to_matrix(e) -> np.ndarray:
    """Exponential maps (..., 3) to matrices (..., 3, 3)."""
    return quat_to_matrix(expmap_to_quat(e))


def matrix_to_expmap(R) -> np.ndarray:
    """Matrices (..., 3, 3) to exponential maps (..., 3) with angle in [0, pi]."""
    return quat_to_expmap(matrix_to_quat(R))


def euler_to_expmap(angles, order: str, *, degrees: bool = False) -> np.ndarray:
    """Euler angles (..., 3) to exponential maps (..., 3) with angle in [0, pi]."""
    return quat_to_expmap(euler_to_quat(angles, order, degrees=degrees))


def expmap_to_euler(e, order: str, *, degrees: bool = False) -> np.ndarray:
    """Exponential maps (..., 3) to Euler angles (..., 3), see :func:`matrix_to_euler`."""
    return matrix_to_euler(expmap_to_matrix(e), order, degrees=degrees)


@njit(cache=True)
def _expmap_continuous_kernel(e: np.ndarray, out: np.ndarray) -> None:
    # e, out: (F, N, 3). For each frame choose, among e + 2 pi k u (u the unit axis, k
    # any integer), the one nearest the previous output: project the previous vector on
    # the line through the origin along u and round to the nearest admissible length.
    two_pi = 2.0 * np.pi
    F, N = e.shape[0], e.shape[1]
    for n in range(N):
        out[0, n, 0] = e[0, n, 0]
        out[0, n, 1] = e[0, n, 1]
        out[0, n, 2] = e[0, n, 2]
    for t in range(1, F):
        for n in range(N):
            x, y, z = e[t, n, 0], e[t, n, 1], e[t, n, 2]
            px, py, pz = out[t - 1, n, 0], out[t - 1, n, 1], out[t - 1, n, 2]
            theta = np.sqrt(x * x + y * y + z * z)
            if theta < 1e-12:
                # identity: the equivalents are the spheres of radius 2 pi k
                pn = np.sqrt(px * px + py * py + pz * pz)
                k = np.floor(pn / two_pi + 0.5)
                if k == 0.0 or pn == 0.0:
                    out[t, n, 0] = x
                    out[t, n, 1] = y
                    out[t, n, 2] = z
                else:
                    f = k * two_pi / pn
                    out[t, n, 0] = px * f
                    out[t, n, 1] = py * f
                    out[t, n, 2] = pz * f
                continue
            ux, uy, uz = x / theta, y / theta, z / theta
            proj = ux * px + uy * py + uz * pz
            k = np.floor((proj - theta) / two_pi + 0.5)
            length = theta + two_pi * k
            out[t, n, 0] = ux * length
            out[t, n, 1] = uy * length
            out[t, n, 2] = uz * length


def expmap_continuous(e) -> np.ndarray:
    """Make a sequence of exponential maps continuous over its first axis.

    Parameters
    ----------
    e : (F, ..., 3) array_like
        Exponential maps, frame axis first (e.g. (F, J, 3)).

    Returns
    -------
    (F, ..., 3) float64
        The same rotations; frame 0 unchanged and each later frame replaced by the
        equivalent exponential map (``e + 2*pi*k*axis``, any integer ``k``) nearest the
        one chosen for the previous frame. This removes both the 2*pi jumps and the
        antipodal flips at 180 degrees, so angles may exceed pi.
    """
    e = _last_dim(e, 3, "exponential maps")
    if e.ndim < 2:
        raise ShapeError(f"exponential maps must have shape (F, ..., 3), got {e.shape}")
    if not np.all(np.isfinite(e)):
        raise ShapeError("exponential maps must be finite")
    shape = e.shape
    flat = np.ascontiguousarray(e.reshape(shape[0], -1, 3))
    out = np.empty_like(flat)
    if flat.shape[0] > 0:
        _expmap_continuous_kernel(flat, out)
    return out.reshape(shape)


def quat_continuous(q) -> np.ndarray:
    """Flip signs of a quaternion sequence (F, ..., 4) so neighbours have dot >= 0."""
    q = _last_dim(q, 4, "quaternions")
    if q.ndim < 2:
        raise ShapeError(f"quaternions must have shape (F, ..., 4), got {q.shape}")
    if q.shape[0] < 2:
        return q.copy()
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.where(dots < 0, -1.0, 1.0)
    sign = np.concatenate([np.ones((1,) + flips.shape[1:]), np.cumprod(flips, axis=0)])
    return q * sign[..., None]
