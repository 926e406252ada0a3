"""What the estimator does not know of the tracker: heavy-tailed noise and a field bias.

* Heavy tails. A magnetic tracker's errors near metal and electrical equipment are not
  Gaussian: rare large errors come far more often than a normal law gives (Hummel et al.,
  "Design and application of an assessment protocol for electromagnetic tracking
  systems", Med. Phys. 32(7), 2005; Franz et al., "Electromagnetic tracking in medicine,
  a review of technology, validation, and applications", IEEE TMI 33(8), 2014). With
  `tracker.noise_dof` = nu > 2 the position noise is Student-t with nu degrees of
  freedom, scaled by sqrt((nu - 2) / nu) so that its standard deviation is the set one.
* Field bias. Conductive and ferromagnetic objects distort the transmitter's field, so
  the reported position is off by a static bias that changes slowly over the workspace
  (Franz et al.; Kindratenko, "A survey of electromagnetic position tracker calibration
  techniques", Virtual Reality 5, 2000). It is modelled as a smooth random field of the
  true position p, per axis j,

      b_j(p) = A sqrt(2/3) sum_k sin(n_k . p / l + phi_jk),   k = 1..3,

  with unit directions n_k and phases phi_jk drawn from the plant's seed, length scale l
  (`tracker.field_bias_length`) and A (`tracker.field_bias`) the bias's RMS per axis over
  the workspace.
"""
from __future__ import annotations

import math

import numpy as np

from .sensors import BLOCK


class StudentStream:
    """Unit-variance Student-t samples (nu > 2 degrees of freedom), three at a time, drawn in blocks.

    Parameters
    ----------
    rng : numpy.random.Generator
        The stream.
    dof : float
        nu, the degrees of freedom [1].
    """

    def __init__(self, rng: np.random.Generator, dof: float) -> None:
        self.rng = rng
        self.dof = dof
        self.scale = math.sqrt((dof - 2.0) / dof)
        self._block: list[list[float]] = []
        self._block_start: dict = {}  # the generator's state the block was drawn from
        self._next = 0

    def draw(self) -> list[float]:
        if self._next == len(self._block):
            self._refill()
            self._next = 0
        self._next += 1
        return self._block[self._next - 1]

    def _refill(self) -> None:
        self._block_start = self.rng.bit_generator.state
        self._block = (self.scale * self.rng.standard_t(self.dof, (BLOCK, 3))).tolist()


class FieldBias:
    """The static position bias b(p) [mm] of a distorted field (module docstring).

    Parameters
    ----------
    amplitude : float
        RMS bias per axis [mm].
    length : float
        Length scale: the bias changes by about its RMS over this distance [mm].
    rng : numpy.random.Generator
        The stream for the field's directions and phases.
    """

    def __init__(self, amplitude: float, length: float, rng: np.random.Generator) -> None:
        directions = rng.standard_normal((3, 3))
        self.directions = (directions / np.linalg.norm(directions, axis=1, keepdims=True) / length).tolist()
        self.phases = rng.uniform(0.0, 2.0 * math.pi, (3, 3)).tolist()  # [axis][k]
        self.weight = amplitude * math.sqrt(2.0 / 3.0)

    def at(self, p: list[float]) -> list[float]:
        x, y, z = p
        angles = [a * x + b * y + c * z for a, b, c in self.directions]
        w = self.weight
        return [w * (math.sin(angles[0] + f0) + math.sin(angles[1] + f1) + math.sin(angles[2] + f2))
                for f0, f1, f2 in self.phases]
