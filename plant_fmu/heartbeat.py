"""Cardiac motion of the phantom's surface: five harmonics per axis, varying with location.

The motion of a surface point at cardiac phase theta_c is

    C_j(theta_c, u) = g_j(u) * A * sum_h  w_jh * cos(2 pi h theta_c + phi_jh)

for axis j in (x, y, z), where A is half the peak-to-peak amplitude set for y at the
reference (anterior) point, w and phi are fixed waveform shapes (the second harmonic
carries 45 to 55 % of the first on every axis) and g_j(u) > 0 is a smooth gain of the
point's normalized position u on the heart ellipsoid. Because the gains differ per
axis, both the amplitude and the direction of the motion change as the robot moves
(the paper's Discussion).

Phase convention: on y (the axis the paper reads the cardiac phase from) the
fundamental has zero phase, so the fundamental of C_y peaks at end-diastole,
theta_c = 0, everywhere on the surface.
"""
from __future__ import annotations

import math

import numpy as np

HARMONICS = np.arange(1, 6)

# Relative harmonic weights and phases [rad] per axis (rows x, y, z).
WEIGHTS = np.array([
    [0.60, 0.33, 0.20, 0.12, 0.07],
    [1.00, 0.45, 0.30, 0.20, 0.12],
    [0.80, 0.40, 0.22, 0.14, 0.08],
])
PHASES = np.array([
    [0.9, 0.2, -0.8, -1.7, -2.6],
    [0.0, -0.6, -1.4, -2.2, -3.0],
    [-0.7, -1.5, -2.4, -3.1, -4.0],
])

# Gain sensitivity to the normalized position, g = exp(GAIN_MATRIX @ (u - u_ref)).
GAIN_MATRIX = np.array([
    [0.0, 0.9, 0.4],
    [0.7, 0.0, 0.5],
    [0.5, 0.6, 0.0],
])
REFERENCE_POINT = np.array([0.0, 0.0, 1.0])


def _peak_to_peak_y() -> float:
    theta = np.linspace(0.0, 1.0, 4001)
    wave = WEIGHTS[1] @ np.cos(2 * np.pi * np.outer(HARMONICS, theta) + PHASES[1][:, None])
    return float(wave.max() - wave.min())


_Y_SPAN = _peak_to_peak_y()


class Heartbeat:
    """Cardiac displacement C(theta_c, u) of the surface point at normalized position u.

    Parameters
    ----------
    peak_to_peak : float
        Peak-to-peak displacement along y at the reference point [mm].
    """

    def __init__(self, peak_to_peak: float) -> None:
        # Scale so that the y waveform at the reference point has the set peak-to-peak.
        self.coefficients = WEIGHTS * (peak_to_peak / _Y_SPAN)
        # w cos(2 pi h theta + phi) = (w cos phi) cos(2 pi h theta) - (w sin phi) sin(2 pi h theta)
        self._cosine_terms = (self.coefficients * np.cos(PHASES)).tolist()
        self._sine_terms = (self.coefficients * np.sin(PHASES)).tolist()

    def gains(self, u: np.ndarray) -> np.ndarray:
        return np.exp(GAIN_MATRIX @ (u - REFERENCE_POINT))

    def locate(self, u: np.ndarray) -> list[float]:
        """What the motion needs of the place: the gains (plant_fmu.template has offsets, too)."""
        return self.gains(u).tolist()

    def motion_phase(self, theta_c: float, share: float, gains: list[float]) -> float:
        """Shechter phase of the y motion itself: the beat's, since y's fundamental peaks at
        end-diastole everywhere."""
        return theta_c

    def displacement(self, theta_c: float, share: float, gains: list[float]) -> list[float]:
        """C at phase theta_c for a location whose `gains` (3) are given (the waveform keeps its
        shape at any rate: systole's `share` is not used). Plain floats, the
        five harmonics' cosines and sines by angle addition, written out: at this size that
        costs half of the same sum over numpy arrays. The axes are written out too: a list
        comprehension would make a function and a closure cell for each of the ten terms it
        reads, on every call."""
        c1, s1 = math.cos(2.0 * math.pi * theta_c), math.sin(2.0 * math.pi * theta_c)
        c2, s2 = c1 * c1 - s1 * s1, 2.0 * s1 * c1
        c3, s3 = c2 * c1 - s2 * s1, s2 * c1 + c2 * s1
        c4, s4 = c3 * c1 - s3 * s1, s3 * c1 + c3 * s1
        c5, s5 = c4 * c1 - s4 * s1, s4 * c1 + c4 * s1
        (ax1, ax2, ax3, ax4, ax5), (ay1, ay2, ay3, ay4, ay5), (az1, az2, az3, az4, az5) = self._cosine_terms
        (bx1, bx2, bx3, bx4, bx5), (by1, by2, by3, by4, by5), (bz1, bz2, bz3, bz4, bz5) = self._sine_terms
        gx, gy, gz = gains
        return [gx * (ax1 * c1 + ax2 * c2 + ax3 * c3 + ax4 * c4 + ax5 * c5
                      - bx1 * s1 - bx2 * s2 - bx3 * s3 - bx4 * s4 - bx5 * s5),
                gy * (ay1 * c1 + ay2 * c2 + ay3 * c3 + ay4 * c4 + ay5 * c5
                      - by1 * s1 - by2 * s2 - by3 * s3 - by4 * s4 - by5 * s5),
                gz * (az1 * c1 + az2 * c2 + az3 * c3 + az4 * c4 + az5 * c5
                      - bz1 * s1 - bz2 * s2 - bz3 * s3 - bz4 * s4 - bz5 * s5)]
