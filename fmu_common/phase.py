"""The phase conventions that the plant and the estimator share (Shechter et al., IEEE TMI
2006, as the paper's section II-E uses them).

* Respiration, theta_r in [-1, 1): 0 at end-expiration, 0..1 inspiration, -1..0
  expiration. The cycle fraction psi = 0 at end-expiration; inspiration takes the fraction
  f_i = ie / (1 + ie) of the cycle, ie the inspiration:expiration time ratio.
* Cardiac, theta_c in [0, 1): 0 at end-diastole.
"""
from __future__ import annotations


def inspiration_fraction(ie_ratio: float) -> float:
    """f_i: the fraction of a breath that inspiration takes."""
    return ie_ratio / (1.0 + ie_ratio)


def respiration_phase(fraction: float, ie_ratio: float) -> float:
    """Shechter's theta_r from the cycle fraction psi since end-expiration (eq. 11)."""
    f_i = inspiration_fraction(ie_ratio)
    if fraction < f_i:
        return fraction / f_i
    return (fraction - f_i) / (1.0 - f_i) - 1.0
