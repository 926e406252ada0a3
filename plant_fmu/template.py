"""A physiological heartbeat: a contraction in systole and a relaxation in diastole.

The phantom's heartbeat (plant_fmu.heartbeat) is a sum of five harmonics, the form the
estimator models. This one is built from the events of the cardiac cycle instead (the
Wiggers diagram; Opie, "Heart Physiology: From Cell to Circulation", 4th ed., 2004, on
the cardiac cycle), as piecewise smooth segments joined with zero slope:

* systole, template coordinate x in [0, 0.42): a short isovolumic contraction, then
  ejection, the wall moving steadily to its end-systolic position;
* diastole, x in [0.42, 1): isovolumic relaxation, rapid filling (three quarters of the
  return), diastasis and the atrial kick before end-diastole (x = 1).

Two shapes are mixed per axis: the chamber's volume V(x) and its twist T(x), which
builds up over systole and unwinds fast in isovolumic relaxation and early filling
(Sengupta et al., "Left ventricular structure and function", JACC 48(10), 2006). Both
have corners where the segments join, so the motion has content beyond the fifth
harmonic.

Timing. The beat's phase theta (0 at end-diastole, uniform in time) is mapped to x
piecewise linearly, systole [0, s) onto [0, 0.42): s is systole's share of this beat.
Systole's duration changes little with the R-R interval L and diastole absorbs the rest
(Weissler, Harris and Schoenfeld, "Systolic time intervals in heart failure in man",
Circulation 37, 1968: ejection time falls by 1.7 ms per beat/min, about 1/7 of the R-R
interval's change at 70 /min):

    T_s(L) = 0.42 L0 + k (L - L0),   s = T_s / L

with L0 the set rate's beat and k = `cardiac.systole_slope`.

Place. Each axis j moves with its own phase offset d_j(u) from end-diastole, smooth in
the point's normalized position u on the heart (the activation spreads over the
ventricles in about 60-80 ms, Durrer et al., "Total excitation of the isolated human
heart", Circulation 41, 1970, and longitudinal, circumferential and radial motion peak
at different times, Sengupta et al.): axis j shows x - d_j(u). The gains g_j(u) of the
phantom's heartbeat scale the axes.
"""
from __future__ import annotations

import numpy as np

from .cycles import SYSTOLE_END
from .heartbeat import GAIN_MATRIX, REFERENCE_POINT

# Segment edges of the template coordinate x (fractions of the beat at the set rate).
CONTRACTION_START = 0.04  # end of isovolumic contraction
RELAXATION_END = SYSTOLE_END + 0.06  # end of isovolumic relaxation
FILLING_END = SYSTOLE_END + 0.24  # end of rapid filling
ATRIAL_START = 0.86  # the atrial kick
UNTWIST_END = SYSTOLE_END + 0.08
FILLED = 0.75  # share of the volume returned by rapid filling
DIASTASIS = 0.07  # share returned in diastasis; the atrial kick returns the rest

# Per axis (x, y, z): weights of volume and twist; the y weights are the reference shape.
MIX = ((0.5, 0.7), (1.0, 0.4), (-0.55, 0.45))

# Phase offsets from end-diastole [cycles], d = OFFSET + OFFSET_GRADIENT @ (u - u_ref).
OFFSET = (0.17, 0.08, -0.12)
OFFSET_GRADIENT = ((0.10, -0.06, 0.04), (0.08, 0.10, 0.0), (-0.05, 0.08, 0.03))

# Systole's share of the beat stays within these bounds at any rate.
SYSTOLE_SHARE = (0.2, 0.7)


def _smooth(s: float) -> float:
    """0 to 1 with zero slope at both ends (the cubic smoothstep)."""
    return s * s * (3.0 - 2.0 * s)


def volume(x: float) -> float:
    """Chamber volume shape, 1 at end-diastole, 0 at end-systole (x in [0, 1))."""
    if x < CONTRACTION_START:
        return 1.0
    if x < SYSTOLE_END:
        return 1.0 - _smooth((x - CONTRACTION_START) / (SYSTOLE_END - CONTRACTION_START))
    if x < RELAXATION_END:
        return 0.0
    if x < FILLING_END:
        return FILLED * _smooth((x - RELAXATION_END) / (FILLING_END - RELAXATION_END))
    if x < ATRIAL_START:
        return FILLED + DIASTASIS * _smooth((x - FILLING_END) / (ATRIAL_START - FILLING_END))
    return FILLED + DIASTASIS + (1.0 - FILLED - DIASTASIS) * _smooth((x - ATRIAL_START) / (1.0 - ATRIAL_START))


def twist(x: float) -> float:
    """Twist shape: builds over systole, unwinds in isovolumic relaxation and early filling."""
    if x < SYSTOLE_END:
        return _smooth(x / SYSTOLE_END)
    if x < UNTWIST_END:
        return 1.0 - _smooth((x - SYSTOLE_END) / (UNTWIST_END - SYSTOLE_END))
    return 0.0


def _means(samples: int = 20000) -> tuple[float, float]:
    x = (np.arange(samples) + 0.5) / samples
    return float(np.mean([volume(v) for v in x])), float(np.mean([twist(v) for v in x]))


_MEAN_VOLUME, _MEAN_TWIST = _means()


def axis_shape(axis: int, x: float) -> float:
    """Axis j's waveform at template coordinate x, zero mean over x."""
    a, b = MIX[axis]
    return a * (volume(x) - _MEAN_VOLUME) + b * (twist(x) - _MEAN_TWIST)


def _span_y(samples: int = 20000) -> float:
    wave = [axis_shape(1, (k + 0.5) / samples) for k in range(samples)]
    return max(wave) - min(wave)


_Y_SPAN = _span_y()


def systole_share(frequency: float, set_frequency: float, slope: float) -> float:
    """s: systole's share of a beat at `frequency`, with systole 0.42 of the set rate's beat."""
    beat, reference = 1.0 / frequency, 1.0 / set_frequency
    share = (SYSTOLE_END * reference + slope * (beat - reference)) / beat
    return min(max(share, SYSTOLE_SHARE[0]), SYSTOLE_SHARE[1])


def coordinate(theta: float, share: float) -> float:
    """Template coordinate x of beat phase theta, systole [0, share) onto [0, 0.42)."""
    if theta < share:
        return theta * (SYSTOLE_END / share)
    return SYSTOLE_END + (theta - share) * ((1.0 - SYSTOLE_END) / (1.0 - share))


def phase_of(x: float, share: float) -> float:
    """The inverse of `coordinate`: beat phase at template coordinate x in [0, 1)."""
    if x < SYSTOLE_END:
        return x * (share / SYSTOLE_END)
    return share + (x - SYSTOLE_END) * ((1.0 - share) / (1.0 - SYSTOLE_END))


class TemplateHeartbeat:
    """Cardiac displacement of the surface point at normalized position u, from the template.

    `locate(u)` gives what depends on the place (gains and offsets), `displacement` the
    motion at beat phase theta with systole's share s of the beat.

    Parameters
    ----------
    peak_to_peak : float
        Peak-to-peak displacement along y at the reference point [mm].
    """

    def __init__(self, peak_to_peak: float) -> None:
        self.scale = peak_to_peak / _Y_SPAN

    def locate(self, u: np.ndarray) -> tuple[list[float], list[float]]:
        """(gains, offsets [cycles]) per axis at normalized position u."""
        du = u - REFERENCE_POINT
        gains = np.exp(GAIN_MATRIX @ du).tolist()
        offsets = (np.asarray(OFFSET) + np.asarray(OFFSET_GRADIENT) @ du).tolist()
        return gains, offsets

    def displacement(self, theta: float, share: float, local: tuple[list[float], list[float]]) -> list[float]:
        x = coordinate(theta, share)
        gains, offsets = local
        scale = self.scale
        return [scale * g * axis_shape(j, (x - d) % 1.0) for j, (g, d) in enumerate(zip(gains, offsets))]

    def motion_phase(self, theta: float, share: float, local: tuple[list[float], list[float]]) -> float:
        """Shechter phase of the y motion itself: 0 where y's own contraction starts
        (x = d_y), the fraction of the beat since."""
        onset = phase_of(local[1][1] % 1.0, share)
        return (theta - onset) % 1.0

