"""FMI 2.0 co-simulation adapter of the estimator: Fourier-series EKF, phases and step synchronizer.

The filter starts from the inputs present at exitInitializationMode; where a host has
not set them by then (the quaternion is still its zero start value), it starts at the
first doStep whose inputs carry a tracker sample, and waits until then. A bad parameter is logged at exitInitializationMode as an
error naming it, and every doStep then returns fmi2Discard (see fmu_common.slave).
"""
from __future__ import annotations

import math

from pythonfmu.default_experiment import DefaultExperiment

from estimator_fmu.estimator import INPUT_NAMES, OUTPUT_NAMES, Estimator
from estimator_fmu.parameters import EstimatorParameters
from fmu_common.slave import DeclaredSlave, zeros

_AXIS = {"x": "x", "y": "y (superior)", "z": "z (anterior)"}

INPUTS: dict[str, tuple[str, str, object, str]] = {}
for _a, _label in _AXIS.items():
    INPUTS[f"tracker.{_a}"] = ("Real", "mm", 0.0, f"Tracker position along {_label}")
for _c, _start in zip("wxyz", (0.0, 0.0, 0.0, 0.0)):  # zero: "not yet measured"
    INPUTS[f"tracker.q{_c}"] = ("Real", "1", _start, f"Tracker orientation quaternion, {_c} component (scalar first, robot to tracker frame)")
INPUTS.update({
    "resp_rate": ("Real", "Hz", 0.25, "Respiration rate from the ventilator"),
    "heart_rate": ("Real", "Hz", 1.16, "Heart rate from the ECG"),
    "drive.vL": ("Real", "mm/s", 0.0, "Left drive-wire velocity"),
    "drive.vR": ("Real", "mm/s", 0.0, "Right drive-wire velocity"),
    "suction.front": ("Boolean", "", True, "Front foot attached: while false the drive wires move E (eq. 5)"),
    "suction.back": ("Boolean", "", True, "Back foot attached"),
    "step_request": ("Boolean", "", False, "The operator's step request"),
    "tracker.valid": ("Boolean", "", True, "The tracker sample is new and usable (false: the filter coasts)"),
    "ventilator.valid": ("Boolean", "", True, "The respiration-rate readout is live (false: it is not used)"),
    "ecg.valid": ("Boolean", "", True, "The heart-rate readout is live (false: it is not used)"),
})

OUTPUTS: dict[str, tuple[str, str, str]] = {}
for _prefix, _what, _unit in (("E", "Robot position on the stationary heart", "mm"),
                              ("F", "Estimated current position E + R + C", "mm"),
                              ("R", "Reconstructed respiratory motion (eq. 2)", "mm"),
                              ("C", "Reconstructed cardiac motion (eq. 3)", "mm"),
                              ("Edot", "Robot velocity from the drive wires (eq. 5)", "mm/s")):
    for _a, _label in _AXIS.items():
        OUTPUTS[f"{_prefix}.{_a}"] = ("Real", _unit, f"{_what}, {_label}")
for _c in "wxyz":
    OUTPUTS[f"q.{_c}"] = ("Real", "1", f"Estimated orientation quaternion, {_c} component")
OUTPUTS.update({
    "resp_phase": ("Real", "1", "Estimated respiration phase: -1..0 expiration, 0..1 inspiration, 0 = end-expiration"),
    "cardiac_phase": ("Real", "1", "Estimated cardiac phase: 0 = end-diastole, systole 0..0.42, diastole 0.42..1"),
    "resp_rate_est": ("Real", "Hz", "Estimated respiration rate"),
    "heart_rate_est": ("Real", "Hz", "Estimated heart rate"),
    "step_permitted": ("Boolean", "", "A step commanded now would start inside both phase windows"),
    "step_command": ("Boolean", "", "Step command to the robot: the request, passed once permitted"),
    "status": ("Integer", "", "0 converging, 1 tracking, 2 stepping, 3 disturbance (slip) detected, 4 position rejected by the gate, 5 restarted (after a run of rejections or a non-finite state), 6 coasting (no valid tracker sample)"),
})
assert tuple(INPUTS) == INPUT_NAMES and tuple(OUTPUTS) == OUTPUT_NAMES, "the FMU interface must match the estimator"


class HeartLanderEstimator(DeclaredSlave):
    author = "HeartLander project"
    description = ("Fourier-series Extended Kalman Filter of respiratory and cardiac motion with HeartLander's "
                   "motion model, phase estimation and a step synchronizer")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    STATE_ATTRIBUTES = DeclaredSlave.STATE_ATTRIBUTES + ("estimator",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.params = EstimatorParameters()
        self.estimator: Estimator | None = None
        self.waiting = False  # logged once that no tracker sample has come yet
        self.inputs = {name: start for name, (_, _, start, _) in INPUTS.items()}
        self.outputs = zeros({name: spec[0] for name, spec in OUTPUTS.items()})
        self.outputs["q.w"] = 1.0
        self.declare_parameters("params")
        # Inputs and outputs by FMI name, read and written directly by the batched get/set
        # (see DeclaredSlave); a set casts to the FMI type.
        for name, (kind, unit, _, text) in INPUTS.items():
            self.declare(name, kind, "input", text, unit=unit, store="inputs")
        for name, (kind, unit, text) in OUTPUTS.items():
            self.declare(name, kind, "output", text, unit=unit, store="outputs")

    def start(self) -> None:
        self.params.validate()
        self._start_filter()

    def _start_filter(self) -> None:
        q = [self.inputs[n] for n in ("tracker.qw", "tracker.qx", "tracker.qy", "tracker.qz")]
        if math.fsum(c * c for c in q) > 0.25:
            self.estimator = Estimator(self.params, self.inputs)
            self.outputs = self.estimator.outputs  # the core's own dict: the getters read it in place

    def step(self, current_time: float, step_size: float) -> bool:
        if self.estimator is None:
            self._start_filter()
            if self.estimator is None:  # no tracker sample yet: wait for one (status stays 0)
                if not self.waiting:
                    self.log(f"t = {current_time:g}: waiting for a tracker sample (the quaternion inputs are zero)")
                    self.waiting = True
                return True
        self.estimator.step(self.inputs, step_size)
        return True
