"""Where each state of eq. (6) lives, and the Fourier regressors of eq. (1)-(3).

The full state of eq. (6) is

    x = [a_x b_x a_y b_y a_z b_z | c_x d_x c_y d_y c_z d_z | E (3) | Edot (3) | w_r w_c | q (4)]

with a, b the Hr respiration and c, d the Hc cardiac Fourier coefficients of each axis.
The position measurement of one axis depends only on that axis's E and coefficients
(eq. 1-3), the velocity is reset from the drive wires (eq. 5) and q and the frequencies
are measured directly, so the filter keeps one block per axis,

    s_j = [E_j, Edot_j, a_j (Hr max), b_j (Hr max), c_j (Hc max), d_j (Hc max)],

padded to a common length across axes (padded slots have zero regressor, covariance
and process noise, and stay zero), plus a frequency block and a quaternion block.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

E_SLOT, EDOT_SLOT = 0, 1
ROWS = 6  # Regressor.rows: H now and ahead, dH/dphi_r, dH/dphi_c, H on the respiration slots, dH/dphi_c ahead
ROW_VIEWS = ("_phases_flat", "_weighted", "now", "ahead")  # Regressor's views of its work arrays


@dataclass(frozen=True)
class Layout:
    """The slots of each axis's block [E, Edot, a, b, c, d] and of the full state (eq. 6), from the
    harmonics: `respiration` (Hr) and `cardiac` (Hc) per axis x, y, z."""

    respiration: tuple[int, int, int]  # Hr per axis
    cardiac: tuple[int, int, int]      # Hc per axis

    @cached_property
    def hr(self) -> int:
        return max(self.respiration)

    @cached_property
    def hc(self) -> int:
        return max(self.cardiac)

    @cached_property
    def block_size(self) -> int:
        return 2 + 2 * self.hr + 2 * self.hc

    @cached_property
    def respiration_slots(self) -> slice:
        return slice(2, 2 + 2 * self.hr)

    @cached_property
    def cardiac_slots(self) -> slice:
        return slice(2 + 2 * self.hr, self.block_size)

    def slices(self) -> dict[str, slice]:
        """Slots of the a, b, c, d coefficient groups inside an axis block."""
        a = 2
        return {"a": slice(a, a + self.hr), "b": slice(a + self.hr, a + 2 * self.hr),
                "c": slice(a + 2 * self.hr, a + 2 * self.hr + self.hc),
                "d": slice(a + 2 * self.hr + self.hc, a + 2 * self.hr + 2 * self.hc)}

    def mask(self) -> np.ndarray:
        """(3, n) True where a slot is a modelled state of that axis."""
        m = np.zeros((3, self.block_size), dtype=bool)
        m[:, E_SLOT] = m[:, EDOT_SLOT] = True
        s = self.slices()
        for j in range(3):
            for group, count in (("a", self.respiration[j]), ("b", self.respiration[j]),
                                 ("c", self.cardiac[j]), ("d", self.cardiac[j])):
                m[j, s[group].start:s[group].start + count] = True
        return m

    def harmonic_numbers(self) -> np.ndarray:
        """Harmonic number h of every slot (0 for E and Edot)."""
        h = np.zeros(self.block_size)
        s = self.slices()
        for group, count in (("a", self.hr), ("b", self.hr), ("c", self.hc), ("d", self.hc)):
            h[s[group]] = np.arange(1, count + 1)
        return h

    # --- the full state vector of eq. (6) ------------------------------------------------------
    @property
    def state_size(self) -> int:
        return 2 * sum(self.respiration) + 2 * sum(self.cardiac) + 3 + 3 + 2 + 4

    def full_indices(self) -> tuple[np.ndarray, np.ndarray, int, int]:
        """(axis, slot) of each axis-block state in the full vector, and the offsets of w and q.

        Returns block_axis, block_slot (arrays over the full-vector positions that belong to
        axis blocks, in full-vector order), then the index of w_r and of q_w.
        """
        s = self.slices()
        axes, slots = [], []
        for groups, counts in ((("a", "b"), self.respiration), (("c", "d"), self.cardiac)):
            for j in range(3):
                for group in groups:
                    for k in range(counts[j]):
                        axes.append(j)
                        slots.append(s[group].start + k)
        for slot in (E_SLOT, EDOT_SLOT):
            for j in range(3):
                axes.append(j)
                slots.append(slot)
        omega = len(axes)
        return np.array(axes), np.array(slots), omega, omega + 2


    def embed(self, axis_blocks: np.ndarray, frequency: list[float], quaternion: float) -> np.ndarray:
        """A full covariance-shaped matrix from per-axis blocks (3, n, n), the frequencies'
        variances and the quaternion's isotropic variance."""
        axes, slots, omega, q = self.full_indices()
        P = np.zeros((self.state_size, self.state_size))
        same_axis = axes[:, None] == axes[None, :]
        block = axis_blocks[axes[:, None], slots[:, None], slots[None, :]]
        P[:omega, :omega] = np.where(same_axis, block, 0.0)
        P[omega, omega], P[omega + 1, omega + 1] = frequency
        P[q:, q:] = quaternion * np.eye(4)
        return P


class Regressor:
    """Row of the measurement Jacobian of eq. (1)-(3) for one axis block, batched over axes.

    h(s_j) = E_j + sum_h a_jh sin(h phi_r) + b_jh cos(h phi_r) + c_jh sin(h phi_c) + d_jh cos(h phi_c),
    where phi_r, phi_c are the accumulated phases sum_i w(i) dt (not w t).

    Parameters
    ----------
    layout : Layout
        The harmonics per axis, which set each block's slots.
    """

    def __init__(self, layout: Layout) -> None:
        self.mask = layout.mask().astype(float)
        s = layout.slices()
        h = layout.harmonic_numbers()
        n = layout.block_size
        # Every slot is sin(h_r phi_r + h_c phi_c + offset): a cosine is a sine a quarter
        # turn on, and E's constant regressor is sin(pi / 2) = 1 (Edot's is sin(0) = 0).
        self.harmonics = np.zeros((n, 2))
        self.harmonics[s["a"], 0] = self.harmonics[s["b"], 0] = h[s["a"]]
        self.harmonics[s["c"], 1] = self.harmonics[s["d"], 1] = h[s["c"]]
        self.offset = np.zeros(n)
        self.offset[s["b"]] = self.offset[s["d"]] = self.offset[E_SLOT] = 0.5 * math.pi
        # the same laid out for `rows`: by cycle, contiguous; the offsets of its five rows (no
        # broadcasting): the derivatives' rows a quarter turn on (cosines); the weights that
        # turn those cosines into dH/dphi (the harmonic numbers) and the last row into H on
        # the respiration slots alone; and the rows' phases
        self.harmonics_by_cycle = self.harmonics.T.copy()
        quarter = self.offset + 0.5 * math.pi
        self.offsets = np.stack([self.offset, self.offset, quarter, quarter, self.offset, quarter])
        respiration = np.zeros(n)
        respiration[layout.respiration_slots] = 1.0
        self.weights = np.stack([self.harmonics_by_cycle[0], self.harmonics_by_cycle[1], respiration,
                                 self.harmonics_by_cycle[1]])
        self.phases = np.zeros((ROWS, 2))
        self.angles = np.zeros((ROWS, n))  # `rows`' work array
        self._views()

    def _views(self) -> None:
        # work arrays and views made once: saves 12 k of 572 k instructions a step
        self._phases_flat = self.phases.ravel()
        self._weighted = self.angles[2:]
        self.now, self.ahead = self.angles[0], self.angles[1]  # `rows`' first two: H now and ahead

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for view in ROW_VIEWS:
            del state[view]  # views of phases and angles: rebuilt on the restored ones
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views()

    def __call__(self, phi_r: float, phi_c: float) -> np.ndarray:
        """(3, n) regressor rows H_j at the given accumulated phases, laid out as the axis blocks:
        [1 (E), 0 (Edot), sin(h phi_r), cos(h phi_r), sin(h phi_c), cos(h phi_c)]."""
        return self.mask * self.row(phi_r, phi_c)

    def row(self, phi_r: float, phi_c: float) -> np.ndarray:
        """(n,) every slot's regressor at the given phases, unmasked (the padded slots of the
        state are zero)."""
        return np.sin(self.harmonics @ (phi_r, phi_c) + self.offset)

    def rows(self, now: tuple[float, float], ahead: tuple[float, float]) -> np.ndarray:
        """(ROWS, n) unmasked rows, every slot's regressor at the phases `now` and `ahead` and its
        changes with them (the padded slots of the state are zero, so one row serves the three
        axes; `ekf.FourierEKF._regress` takes their products with the state in one call):

            0  H at `now` (eq. 1-3)              2  dH/dphi_r at `now`
            1  H at `ahead`                      3  dH/dphi_c at `now`
                                                 4  H at `now` on the respiration slots (R = x . row)
                                                 5  dH/dphi_c at `ahead`

        A slot's change with a cycle's phase is h cos of its angle, the sine a quarter turn on;
        each slot has one harmonic, so the angles are exact products. The rows are written into
        one work array (`_views`): the result is valid until the next call."""
        phi_r, phi_c = now
        self._phases_flat[...] = (phi_r, phi_c, *ahead, phi_r, phi_c, phi_r, phi_c, phi_r, phi_c, *ahead)
        angle = np.dot(self.phases, self.harmonics_by_cycle, out=self.angles)
        angle += self.offsets
        np.sin(angle, out=angle)
        self._weighted *= self.weights
        return angle
