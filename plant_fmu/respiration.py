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

Per-axis offsets (`respiration.offsets`). The heart does not follow the breath rigidly:
its motion lags or leads the diaphragm differently on each axis and at each place on
its surface, and differs between inspiration and expiration (McLeish et al., "A study
of the motion and deformation of the heart due to respiration", IEEE TMI 21(9), 2002;
Shechter et al. 2004 report the hysteresis of the coronary arteries' respiratory
motion). Axis j of the translation then runs at the ventilator's cycle fraction less an
offset d_j(u), smooth in the point's normalized position u on the heart (as the cardiac
offsets of plant_fmu.template); the rotation stays with the ventilator's phase.
"""
from __future__ import annotations

import math

import numpy as np

from fmu_common.phase import respiration_phase

from .cycles import respiration_displacement
from .heartbeat import REFERENCE_POINT

# Per-axis phase offsets from end-expiration [cycles], d = OFFSET + OFFSET_GRADIENT @ (u - u_ref).
OFFSET = (0.08, 0.03, -0.06)
OFFSET_GRADIENT = ((0.05, 0.03, 0.02), (0.04, -0.05, 0.0), (-0.03, 0.04, 0.02))


def axis_offsets(u: np.ndarray) -> list[float]:
    """d_j(u) [cycles] per axis at normalized position u."""
    return (np.asarray(OFFSET) + np.asarray(OFFSET_GRADIENT) @ (u - REFERENCE_POINT)).tolist()


def axis_phases(fraction: float, offsets: list[float], ie_ratio: float) -> list[float]:
    """Each axis's respiration phase theta_r at the ventilator's cycle fraction psi."""
    return [respiration_phase((fraction - d) % 1.0, ie_ratio) for d in offsets]


class RespiratoryMotion:
    """Translation and rotation of the heart at respiration phase theta_r.

    Parameters
    ----------
    amplitude_y : float
        Peak-to-peak travel along y [mm].
    travel_x, travel_z : float
        Peak-to-peak travel along x and z [mm].
    rotation_deg : float
        Peak-to-peak rotation about x through `center` [deg].
    center : list of float
        The rotation's centre (x, y, z) [mm].
    """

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

    def translation(self, thetas: list[float]) -> list[float]:
        """T with each axis at its own phase (x, y, z)."""
        return [-0.5 * self.travel_x * math.cos(math.pi * thetas[0]), respiration_displacement(thetas[1], self.amplitude_y),
                -0.5 * self.travel_z * math.cos(math.pi * thetas[2])]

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

