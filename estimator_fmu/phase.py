"""Physiological phases from the Fourier coefficients (section II-E, eq. 9-12).

Each harmonic n of a cycle, alpha_n sin(n phi) + beta_n cos(n phi) = A_n cos(n phi - phi_n),
has the phase shift phi_n = atan2(alpha_n, beta_n) (eq. 9-10). The fraction of the cycle
elapsed since the fundamental's peak is psi = ((phi - phi_1) / 2 pi) mod 1, and the
phases in Shechter's notation follow (eq. 11-12), matching the plant's definitions:

* cardiac: theta_c = psi (the fundamental along the phase axis peaks at end-diastole);
* respiration: psi = 0 at end-expiration, theta_r = psi / f_i during inspiration
  (f_i = ie / (1 + ie)) and (psi - f_i) / (1 - f_i) - 1 during expiration.

With an I:E ratio other than 1:1 the respiratory displacement is no longer symmetric
about end-expiration, and its fundamental peaks off it: inspiration (the fast half)
pulls the fundamental's peak toward itself. Taking the displacement's shape as
cos(pi theta_r) (the phantom's slide, and the half-cosine per phase of Lujan's breathing
model), the offset is that shape's fundamental phase, `fundamental_peak(ie)`; the cycle
fraction since end-expiration is the fraction since the fundamental's peak plus it.
"""
from __future__ import annotations

import math

from fmu_common.phase import inspiration_fraction

TWO_PI = 2.0 * math.pi


def cycle_fraction(phi: float, sine: float, cosine: float) -> float:
    """psi in [0, 1): the cycle fraction since the peak of the fundamental (eq. 9-10)."""
    return ((phi - math.atan2(sine, cosine)) / TWO_PI) % 1.0


def fundamental_peak(ie_ratio: float) -> float:
    """Cycle fraction at which the fundamental of cos(pi theta_r(psi)) peaks: (f_i - 1/2) / 2,
    half-way between end-expiration and the shift of end-inspiration from mid-cycle (the
    tests check it against the shape's discrete Fourier transform)."""
    return 0.5 * (inspiration_fraction(ie_ratio) - 0.5)


def respiration_unwrapped(theta_r: float, ie_ratio: float) -> float:
    """Monotonic map of theta_r in [-1, 1] onto one cycle, [f_i, 1 + f_i] (inverse of eq. 11)."""
    f_i = inspiration_fraction(ie_ratio)
    if theta_r <= 0.0:
        return f_i + (theta_r + 1.0) * (1.0 - f_i)
    return 1.0 + theta_r * f_i
