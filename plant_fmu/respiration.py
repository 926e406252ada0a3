"""Respiratory motion of the whole heart: translation on three axes and a rotation.

The phantom's slide moves the heart along y only (section II-A). In vivo the heart also
moves anteriorly and rotates with each breath (the paper's Discussion): Shechter et al.
(IEEE TMI 23(8), 2004) measured mostly superior-inferior translation of about 5 mm,
1 to 2 mm anterior-posterior and up to 3.5 degrees of rotation over a breath. All
components follow the slide's waveform s(theta_r) = cos(pi theta_r) (+1 at end-
expiration, -1 at end-inspiration, zero mean over a cycle for every I:E ratio):

    T(theta_r) = (A_y / 2) s e_y - (T_x e_x + T_z e_z) s / 2
    alpha(theta_r) = -(Phi / 2) s           rotation about x through the heart's centre

with A_y the slide's peak-to-peak travel (the heart moves inferior on inspiration),
T_x, T_z the signed travel from end-expiration to end-inspiration and Phi the
peak-to-peak rotation. A surface point p then sits at c + Rx(alpha) (p - c) + T.
"""
from __future__ import annotations

import math

from .cycles import respiration_displacement


class RespiratoryMotion:
    """Translation and rotation of the heart at respiration phase theta_r."""

    def __init__(self, amplitude_y: float, travel_x: float, travel_z: float, rotation_deg: float,
                 center: list[float]) -> None:
        self.amplitude_y = amplitude_y
        self.travel_x, self.travel_z = travel_x, travel_z
        self.rotation = math.radians(rotation_deg)
        self.center = center

    @property
    def planar(self) -> bool:
        """Whether the motion is the phantom's: along y alone, without rotation."""
        return self.travel_x == 0.0 and self.travel_z == 0.0 and self.rotation == 0.0

    def translation(self, theta_r: float) -> list[float]:
        s = math.cos(math.pi * theta_r)
        return [-0.5 * self.travel_x * s, respiration_displacement(theta_r, self.amplitude_y), -0.5 * self.travel_z * s]

    def angle(self, theta_r: float) -> float:
        """Rotation about x [rad]: positive on inspiration (the anterior surface turns caudally)."""
        return -0.5 * self.rotation * math.cos(math.pi * theta_r)

    def rotate(self, point: list[float], alpha: float) -> list[float]:
        """Rx(alpha) (point - c) + c."""
        c, s = math.cos(alpha), math.sin(alpha)
        y, z = point[1] - self.center[1], point[2] - self.center[2]
        return [point[0], self.center[1] + c * y - s * z, self.center[2] + s * y + c * z]


def rotate_vector(v: list[float], alpha: float) -> list[float]:
    """Rx(alpha) v."""
    c, s = math.cos(alpha), math.sin(alpha)
    return [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]]


def turn_quaternion(q: list[float], alpha: float) -> list[float]:
    """q_x(alpha) * q: the sensor's orientation after the heart turned by alpha about x (w >= 0)."""
    cw, sx = math.cos(0.5 * alpha), math.sin(0.5 * alpha)
    w, x, y, z = q
    out = [cw * w - sx * x, cw * x + sx * w, cw * y - sx * z, cw * z + sx * y]
    return out if out[0] >= 0.0 else [-v for v in out]
