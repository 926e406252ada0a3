"""F predicted ahead, for a tool that follows the heart with a latency: the filter's own
model carried forward, its state unchanged.

Over a horizon h the model of eq. (1)-(5) and (7) gives

    F(t + h) = E + h Edot + R(phi_r + w_r h) + C(phi_c + w_c h) + D(t + h),

the Fourier coefficients and the frequencies held (their prediction is a random walk, eq. 7)
and Edot held (eq. 5, the drive wires' velocity now; zero while the front foot is attached);
the aperiodic component D decays from its phasor's row at the advanced phase (`aperiodic`, eq. 7 there).
At h = 0 it is F itself. One regressor evaluation per step: cheap enough for every step.
"""
from __future__ import annotations

from .layout import EDOT_SLOT


def ahead(ekf, horizon: float) -> list[float]:
    """F (x, y, z) [mm] `horizon` seconds after the filter's current time (a FourierEKF).

    The regressor of eq. (1)-(3) at the phases carried forward, without its mask: the padded
    slots of the state are zero (layout). Edot's slot of the row holds the horizon (its
    regressor is zero), so that one product x . row is the sum. The filter evaluates that
    product for its own `prediction.horizon` with each prediction (`FourierEKF.readout`, at
    `readout_at`), and the estimator writes its outputs before any update changes the state;
    any other horizon, or phases changed since, take a fresh evaluation.
    """
    (phi_r, phi_c), (w_r, w_c) = ekf.phi, ekf.frequencies.omega
    if ekf.readout_at == (horizon, phi_r, phi_c, w_r, w_c):
        return list(ekf.readout[1])
    row = ekf.regressor.row(phi_r + w_r * horizon, phi_c + w_c * horizon)
    row[EDOT_SLOT] = horizon
    if ekf.aperiodic is not None:
        D = ekf.aperiodic.slot
        row[D], row[D + 1] = ekf.aperiodic.row_ahead(w_c, horizon)
    return (ekf.axes.x @ row).tolist()
