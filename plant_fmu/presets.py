"""Named parameter sets of the plant, by FMU variable name.

PORCINE: an in-vivo-like heart, harder than the paper's phantom in every respect its
Discussion names (respiratory motion on all axes with rotation, a larger heartbeat,
non-periodic components, variable rates). Sources:

* Heart rate near 1.5 Hz (90 /min) in anaesthetized domestic pigs (Hannon, Bossone and
  Wade, "Normal physiological values for conscious pigs used in biomedical research",
  Lab. Anim. Sci. 40(3), 1990, give 80 to 120 /min; anaesthesia sits at its low end),
  7 % beat-to-beat rate variability, a 3 % respiratory sinus arrhythmia and one
  ectopic beat in about fifty (Task Force of the ESC and NASPE, "Heart rate
  variability: standards of measurement", Circulation 93, 1996).
* Ventilation at 0.3 Hz (18 /min) with a 1:2 inspiration:expiration ratio, the usual
  settings for swine (Swindle, "Swine in the Laboratory", 2nd ed., CRC Press, 2007).
* Respiratory motion (Shechter, Ozturk, Resar and McVeigh, "Respiratory motion of the
  heart from free breathing coronary angiograms", IEEE TMI 23(8), 2004): about 5 mm
  caudal on inspiration (3.2 mm of translation plus what the rotation adds at the
  anterior surface, 30 mm from the rotation's axis), 1.5 mm anterior, 0.8 mm to the
  left, and 3.5 degrees of rotation.
* Cardiac motion of 10 mm peak to peak at the reference point, 7 to 10 mm on the
  other axes (Shechter, Resar and McVeigh, "Displacement and velocity of the coronary
  arteries: cardiac and respiratory motion", IEEE TMI 25(3), 2006, the paper's ref.
  [10], measured 5 to 15 mm), from the physiological template (plant_fmu.template): a
  contraction in systole and a relaxation in diastole, with per-axis phase offsets that
  vary over the surface, and the respiratory motion's own per-axis offsets
  (plant_fmu.respiration).
* A slow drift of the whole heart, 0.5 mm per axis with a 20 s time constant.

The ECG reads the heart rate from the last completed R-R interval, as a monitor does
(the default of every preset; `ecg.oracle = true` reads the current beat's true rate).
"""
from __future__ import annotations

PORCINE: dict[str, float | bool] = {
    "respiration.frequency": 0.3,
    "respiration.ie_ratio": 0.5,
    "respiration.amplitude": 3.2,
    "respiration.travel.x": 0.8,
    "respiration.travel.z": 1.5,
    "respiration.rotation": 3.5,
    "cardiac.frequency": 1.5,
    "cardiac.amplitude": 10.0,
    "cardiac.template": True,
    "respiration.offsets": True,
    "cardiac.variability": 0.07,
    "cardiac.rsa": 0.03,
    "cardiac.ectopic_probability": 0.02,
    "drift.amplitude": 0.5,
    "drift.time_constant": 20.0,
}
