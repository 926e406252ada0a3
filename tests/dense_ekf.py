"""The same EKF in textbook form, with full matrices over the state of eq. (6).

    predict:  x <- F x + B u,            P <- F P F^T + Q
    update:   S = H P H^T + R,  K = P H^T S^-1,  x <- x + K (z - H x),
              P <- (I - K H) P (I - K H)^T + K R K^T,  then q <- q / |q|

with z = [tracker position (3), quaternion (4), rates (2, in rad/s)]. It is the
reference that the block filter (`ekf.FourierEKF`) must reproduce, and the "naive
dense" line of the cost benchmark. Model matrices come from `dense_model`, which the
benchmark also hands to FilterPy.
"""
from __future__ import annotations

import numpy as np

from estimator_fmu.aperiodic import decay, stationary_variance, turn
from estimator_fmu.ekf import TWO_PI, ZERO_ROTATION, FourierEKF, TurnModel
from estimator_fmu.layout import E_SLOT, EDOT_SLOT
from fmu_common.quaternion import exp_map


class DenseModel:
    """F, B, H, R and Q of a FourierEKF's model, as full matrices over eq. (6)'s state."""

    def __init__(self, ekf: FourierEKF) -> None:
        self.ekf = ekf
        layout = ekf.layout
        self.n = layout.state_size
        self.axes, self.slots, self.omega, self.q = layout.full_indices()
        self.position = position = {(int(a), int(s)): i for i, (a, s) in enumerate(zip(self.axes, self.slots))}
        self.E = np.array([position[(j, E_SLOT)] for j in range(3)])
        self.Edot = np.array([position[(j, EDOT_SLOT)] for j in range(3)])
        self.cardiac = [np.array([position[(j, s)] for s in range(layout.cardiac_slots.start, layout.cardiac_slots.stop)
                                  if (j, s) in position]) for j in range(3)]
        self.F = np.eye(self.n)
        self.F[self.Edot, self.Edot] = 0.0  # Edot is reset from the drive wires (eq. 5)
        slot = layout.aperiodic_slot  # D's phasor (p, q) of each axis (estimator_fmu.aperiodic), if modelled
        self.D = None if slot is None else [(position[(j, slot)], position[(j, slot + 1)]) for j in range(3)]
        self.R = np.diag([ekf.position_variance] * 3 + [ekf.quaternion_variance] * 4 + ekf.rate_variances)

    def transition(self, rotation: list[float]) -> np.ndarray:
        """F with q's block turned by a known rotation (the TurnModel's)."""
        if rotation is ZERO_ROTATION:
            return self.F
        F = self.F.copy()
        F[self.q:self.q + 4, self.q:self.q + 4] = right_multiplication(exp_map(rotation))
        return F

    def aperiodic(self, F: np.ndarray, P: np.ndarray, rate_hz: float, dt: float, first: bool) -> np.ndarray:
        """F with each axis's phasor (p, q) decaying by rho (aperiodic, eq. 3); D's stationary
        start variance written into P at the first prediction."""
        if self.D is None:
            return F
        component = self.ekf.aperiodic
        rho, theta = decay(component.damping, dt), turn(component.resonance, rate_hz, dt)
        F = F.copy()
        for j, (p, q) in enumerate(self.D):
            F[p, p] = F[q, q] = rho
            if first:
                P[p, p] = P[q, q] = stationary_variance(component.rate[j] * dt, rho, theta)
        return F

    def aperiodic_noise(self, Q: np.ndarray, psi: float, dt: float) -> None:
        """The phasors' driving variance along g = [cos, -sin] of the resonance's phase psi (eq. 3)."""
        if self.D is None:
            return
        component = self.ekf.aperiodic
        g = np.array([np.cos(psi), -np.sin(psi)])
        for j, pair in enumerate(self.D):
            Q[np.ix_(pair, pair)] += component.rate[j] * dt * np.outer(g, g)

    def B(self, dt: float) -> np.ndarray:
        """Input matrix of the world-frame velocity u (3): E += dt u, Edot = u."""
        B = np.zeros((self.n, 3))
        B[self.E, np.arange(3)] = dt
        B[self.Edot, np.arange(3)] = 1.0
        return B

    def Q(self, x: np.ndarray, dt: float, wire_speed: float, front_free: bool, turn: TurnModel) -> np.ndarray:
        noise = self.ekf.process_terms(dt, wire_speed, front_free, turn)
        n = noise.axes.shape[1]
        blocks = np.zeros((3, n, n))
        blocks[:, np.arange(n), np.arange(n)] = noise.axes
        Q = self.ekf.layout.embed(blocks, noise.frequencies, noise.quaternion)
        if noise.cardiac_gain:
            for idx in self.cardiac:
                s = x[idx]
                Q[np.ix_(idx, idx)] += noise.cardiac_gain * np.outer(s, s)
        for sines, cosines, harmonics, rate in self.ekf._phase_noise:
            for j in range(3):
                pairs = [(self.position[(j, c)], self.position[(j, d)], h) for c, d, h in
                         zip(range(sines.start, sines.stop), range(cosines.start, cosines.stop), harmonics)
                         if (j, c) in self.position]
                if pairs:
                    c, d, h = (np.array(v) for v in zip(*pairs))
                    J = np.concatenate((-h * x[d], h * x[c]))
                    idx = np.concatenate((c, d))
                    Q[np.ix_(idx, idx)] += rate * dt * np.outer(J, J)
        return Q

    def H(self, phi: list[float], psi: float = 0.0) -> np.ndarray:
        rows = self.ekf.regressor(*phi)
        if self.D is not None:  # D's phasor's row, at the resonance's own phase (aperiodic, eq. 2)
            D = self.ekf.layout.aperiodic_slot
            rows[:, D], rows[:, D + 1] = np.sin(psi), np.cos(psi)
        H = np.zeros((9, self.n))
        for i, (a, s) in enumerate(zip(self.axes, self.slots)):
            H[a, i] = rows[a, s]
        H[3:7, self.q:self.q + 4] = np.eye(4)
        H[7, self.omega], H[8, self.omega + 1] = 1.0, 1.0
        return H

    def velocity(self, x: np.ndarray, wire_speed: float, front_free: bool) -> np.ndarray:
        if not front_free:
            return np.zeros(3)
        w, qx, qy, qz = x[self.q:self.q + 4]
        return wire_speed * np.array([1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy + w * qz), 2.0 * (qx * qz - w * qy)])

    def measurement(self, x: np.ndarray, position: np.ndarray, quaternion: np.ndarray, rates_hz: np.ndarray) -> np.ndarray:
        q = np.asarray(quaternion, dtype=float)
        if q @ x[self.q:self.q + 4] < 0.0:  # q and -q are the same rotation
            q = -q
        return np.concatenate((position, q, TWO_PI * np.asarray(rates_hz, dtype=float)))


class DenseEKF:
    """Full-matrix EKF started from a FourierEKF's state and covariance."""

    def __init__(self, ekf: FourierEKF) -> None:
        self.model = DenseModel(ekf)
        self.x = ekf.state_vector()
        self.P = ekf.covariance()
        self.phi = list(ekf.phi)
        self.psi = ekf.aperiodic.phase if ekf.aperiodic is not None else 0.0  # D's phase
        self.turn = TurnModel()
        self.steps = 0

    def predict(self, dt: float, wire_speed: float, front_free: bool) -> None:
        m = self.model
        u = m.velocity(self.x, wire_speed, front_free)
        F = m.transition(self.turn.rotation(list(self.x[m.q:m.q + 4]), wire_speed * dt if front_free else 0.0))
        rate_hz = self.x[m.omega + 1] / TWO_PI
        F = m.aperiodic(F, self.P, rate_hz, dt, self.steps == 0)
        self.steps += 1
        self.x = F @ self.x + m.B(dt) @ u
        Q = m.Q(self.x, dt, wire_speed, front_free, self.turn)
        m.aperiodic_noise(Q, self.psi, dt)
        self.P = F @ self.P @ F.T + Q
        omega = self.x[m.omega:m.omega + 2]
        self.phi = [(phi + w * dt) % TWO_PI for phi, w in zip(self.phi, omega)]
        if m.D is not None:
            self.psi = (self.psi + TWO_PI * m.ekf.aperiodic.resonance * rate_hz * dt) % TWO_PI

    def update(self, position: np.ndarray, quaternion: np.ndarray, rates_hz: np.ndarray) -> None:
        m = self.model
        H = m.H(self.phi, self.psi)
        z = m.measurement(self.x, position, quaternion, rates_hz)
        S = H @ self.P @ H.T + m.R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - H @ self.x)
        A = np.eye(m.n) - K @ H
        self.P = A @ self.P @ A.T + K @ m.R @ K.T
        q = self.x[m.q:m.q + 4]
        self.x[m.q:m.q + 4] = q / np.linalg.norm(q)


def right_multiplication(d: list[float]) -> np.ndarray:
    """The 4x4 matrix M with M q = q * d."""
    w, x, y, z = d
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])
