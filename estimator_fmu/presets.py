"""Named estimator settings, by FMU variable name, for the plant presets of the same name.

PORCINE (plant_fmu.presets.PORCINE):
* respiration harmonics on every axis, three on y (the 1:2 ratio makes the breath
  asymmetric: its second and third harmonics carry 18 % and 6 % of the first) and two
  on x and z, where the motion is smaller;
* `respiration.ie_ratio` = 0.5, so that the respiration phase is mapped for the 1:2
  ratio (estimator_fmu.phase);
* a cardiac prior wide enough for a 10 mm heartbeat;
* a faster random walk of E, which must follow the heart's slow drift (a drift of the
  whole heart cannot be told from the robot's position on it), and that drift's size,
  0.5 mm per axis, in E's standard deviation (`uncertainty.drift`);
* a slip threshold (`disturbance.threshold`) of 150: the heartbeat's content beyond five
  harmonics and the heavy-tailed tracker noise push the averaged innovations past the
  default 35 about thirteen times a minute with no slip, each time letting E jump by a
  millimetre or two (docs/estimator-adaptive.md; a 3 mm slip was caught late by 35 too).
Rate tracking and the innovation gate keep their defaults.
"""
from __future__ import annotations

PORCINE: dict[str, float] = {
    "harmonics.respiration.x": 2,
    "harmonics.respiration.y": 3,
    "harmonics.respiration.z": 2,
    "respiration.ie_ratio": 0.5,
    "init.cardiac_std": 5.0,
    "process.position": 0.01,
    "uncertainty.drift": 0.5,
    "disturbance.threshold": 150.0,
}
