"""Unit quaternions (w, x, y, z), scalar first, shared by the plant and the estimator.

A quaternion q gives the sensor's orientation, R(q) taking the robot frame to the tracker
frame (paper eq. 5); q and -q are the same rotation. These run once or twice per step on
four numbers, so they are written out on plain floats: numpy's or scipy's per-call
overhead (1-10 us) is larger than the arithmetic.
"""
from __future__ import annotations

import math

import numpy as np


def multiply(p: list[float], q: list[float]) -> list[float]:
    """The Hamilton product p * q."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return [pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw]


def conjugate(q: list[float]) -> list[float]:
    """q*: the inverse rotation of a unit quaternion."""
    return [q[0], -q[1], -q[2], -q[3]]


def exp_map(rotation: list[float]) -> list[float]:
    """The unit quaternion of a rotation vector [rad] (axis times angle); NaN where the angle
    is not finite (math.sin refuses inf): no rotation is known."""
    rx, ry, rz = rotation
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        return [1.0, 0.5 * rx, 0.5 * ry, 0.5 * rz]
    if not angle < math.inf:
        return [math.nan] * 4
    scale = math.sin(0.5 * angle) / angle
    return [math.cos(0.5 * angle), rx * scale, ry * scale, rz * scale]


def log_map(q: list[float]) -> list[float]:
    """The rotation vector [rad] of a unit quaternion, the shorter way round."""
    w, x, y, z = q if q[0] >= 0.0 else [-c for c in q]
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return [2.0 * x, 2.0 * y, 2.0 * z]
    angle = 2.0 * math.atan2(s, w)
    return [angle * c / s for c in (x, y, z)]


def canonical(q: list[float]) -> list[float]:
    """q normalized to unit length, on the hemisphere w >= 0."""
    w, x, y, z = q
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    scale = 1.0 / norm if w >= 0.0 else -1.0 / norm
    return [w * scale, x * scale, y * scale, z * scale]


def perturb(q: list[float], rotation: list[float]) -> list[float]:
    """q * exp(rotation / 2) in the canonical form: q turned by a small rotation [rad] in the
    robot frame (a sensor's orientation noise)."""
    return canonical(multiply(q, exp_map(rotation)))


def turn_about_x(q: list[float], alpha: float) -> list[float]:
    """q_x(alpha) * q with w >= 0: q after the world turned by alpha [rad] about its x axis."""
    cw, sx = math.cos(0.5 * alpha), math.sin(0.5 * alpha)
    w, x, y, z = q
    out = [cw * w - sx * x, cw * x + sx * w, cw * y - sx * z, cw * z + sx * y]
    return out if out[0] >= 0.0 else [-v for v in out]


def from_matrix(r: np.ndarray) -> np.ndarray:
    """The unit quaternion, w >= 0, of a rotation matrix (Shepperd's method: the largest of
    the four diagonal combinations is the divisor, so it stays accurate near 180 degrees)."""
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = np.array([0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s])
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = np.array([(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s])
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = np.array([(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = np.array([(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s])
    q /= math.sqrt(q @ q)
    return q if q[0] >= 0.0 else -q
