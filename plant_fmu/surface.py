"""The stationary heart's surface (an ellipsoid) and the robot's frame on it.

Tracker frame: x to the patient's left, y superior (the respiration slide's axis),
z anterior. The heart is an ellipsoid centred at `center` with semi-axes `radii`.

Robot frame: x forward (the heading, tangent to the surface), z along the outward
surface normal, y = z cross x (to the robot's left). The paper's text names z
"downward" together with y "left", which is not a right-handed frame; only the
x axis enters the motion model (eq. 5), and we keep the frame right-handed.
"""
from __future__ import annotations

import math

import numpy as np


class Ellipsoid:
    """The heart's surface, an ellipsoid in the tracker frame.

    Parameters
    ----------
    center : numpy.ndarray
        Its centre (x, y, z) [mm].
    radii : numpy.ndarray
        Its semi-axes along x, y and z [mm].
    """

    def __init__(self, center: np.ndarray, radii: np.ndarray) -> None:
        self.center = np.asarray(center, dtype=float)
        self.radii = np.asarray(radii, dtype=float)

    def point(self, azimuth: float, elevation: float) -> np.ndarray:
        """Surface point at azimuth (about y, from +z toward +x) and elevation (toward +y) [rad]."""
        u = np.array([math.cos(elevation) * math.sin(azimuth),
                      math.sin(elevation),
                      math.cos(elevation) * math.cos(azimuth)])
        return self.center + self.radii * u

    def normalized(self, p: np.ndarray) -> np.ndarray:
        """The unit-sphere coordinates u of a point (u = (p - c) / radii, |u| = 1 on the surface)."""
        return (p - self.center) / self.radii

    def project(self, p: np.ndarray) -> np.ndarray:
        """Radial retraction of a point onto the surface."""
        u = self.normalized(p)
        return self.center + self.radii * (u / math.sqrt(u @ u))

    def normal(self, p: np.ndarray) -> np.ndarray:
        g = (p - self.center) / self.radii**2
        return g / math.sqrt(g @ g)


def tangent_heading(normal: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The unit projection of a direction onto the tangent plane of a normal."""
    h = direction - (direction @ normal) * normal
    return h / math.sqrt(h @ h)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """3-vector cross product (numpy's general np.cross costs ten times more here)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def rotate_about(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of v about a unit axis."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + cross(axis, v) * s + axis * (axis @ v) * (1.0 - c)


def frame_matrix(heading: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Rotation matrix whose columns are the robot's x, y, z axes in the tracker frame."""
    left = cross(normal, heading)
    return np.array([heading, left, normal]).T

