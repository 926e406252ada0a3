"""FMI 2.0 co-simulation adapter of the plant: HeartLander on the physiological motion phantom.

A bad parameter is logged at exitInitializationMode as an error naming it, and every
doStep then returns fmi2Discard (see fmu_common.slave). The interface tables are built
by loops, not by functions: a function defined in this module makes pythonfmu 0.7.0
crash the host when it instantiates the FMU.
"""
from __future__ import annotations

from pythonfmu.default_experiment import DefaultExperiment

from fmu_common.slave import DeclaredSlave, zeros
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import OUTPUT_NAMES, Plant

_AXIS = {"x": "x (patient's left)", "y": "y (superior)", "z": "z (anterior)"}

OUTPUTS: dict[str, tuple[str, str, str]] = {}
for _a, _label in _AXIS.items():
    OUTPUTS[f"tracker.{_a}"] = ("Real", "mm", f"Measured sensor position along {_label}, with noise")
for _c in ("w", "x", "y", "z"):
    OUTPUTS[f"tracker.q{_c}"] = ("Real", "1", f"Measured orientation quaternion, {_c} component (scalar first, robot to tracker frame, qw >= 0)")
OUTPUTS.update({
    "resp_rate": ("Real", "Hz", "Respiration rate read from the ventilator"),
    "heart_rate": ("Real", "Hz", "Heart rate read from the ECG"),
    "drive.vL": ("Real", "mm/s", "Left drive-wire velocity (positive = extending)"),
    "drive.vR": ("Real", "mm/s", "Right drive-wire velocity (positive = extending)"),
    "suction.front": ("Boolean", "", "Front foot attached by suction"),
    "suction.back": ("Boolean", "", "Back foot attached by suction"),
    "step_request": ("Boolean", "", "The operator's step request, pending until the robot accepts a step command"),
    # the estimator's inputs, in its order: a host can pass them on in one batch
    "tracker.valid": ("Boolean", "", "The tracker sample is new; false in a dropout, when the outputs hold the last sample"),
    "ventilator.valid": ("Boolean", "", "The ventilator's readout is live; false once it stopped (resp_rate then holds)"),
    "ecg.valid": ("Boolean", "", "The ECG's readout is live; false once it stopped (heart_rate then holds)"),
})
for _prefix, _what in (("truth.E", "True front-foot location on the stationary heart"),
                       ("truth.F", "True (noiseless) sensor position"),
                       ("truth.R", "True respiratory displacement"),
                       ("truth.C", "True cardiac displacement")):
    for _a, _label in _AXIS.items():
        OUTPUTS[f"{_prefix}.{_a}"] = ("Real", "mm", f"{_what}, {_label}")
for _c in ("w", "x", "y", "z"):
    OUTPUTS[f"truth.q{_c}"] = ("Real", "1", f"True orientation quaternion, {_c} component")
OUTPUTS.update({
    "truth.resp_phase": ("Real", "1", "True respiration phase: -1..0 expiration, 0..1 inspiration, 0 = end-expiration"),
    "truth.cardiac_phase": ("Real", "1", "True cardiac phase: 0 = end-diastole, systole 0..0.42, diastole 0.42..1"),
    "truth.resp_rate": ("Real", "Hz", "True respiration rate of the current cycle"),
    "truth.heart_rate": ("Real", "Hz", "True heart rate of the current beat"),
    "truth.stepping": ("Boolean", "", "A step is under way (from the accepted command until the back foot is attached)"),
    "truth.slipping": ("Boolean", "", "The front foot is slipping"),
    "truth.step_count": ("Integer", "", "Number of steps completed"),
    "truth.gait_phase": ("Integer", "", "Gait phase: 0 idle, 1 release front, 2 extend, 3 attach front, 4 release back, 5 retract, 6 attach back"),
})
OUTPUTS.update({
    "truth.dropout": ("Boolean", "", "A tracker dropout is under way"),
    "truth.outlier": ("Boolean", "", "The tracker position is an injected outlier"),
    "truth.q_glitch": ("Boolean", "", "The tracker quaternion is an injected glitch (sign-flipped or non-unit)"),
})
for _prefix, _what in (("truth.distortion", "Injected magnetic distortion of the tracker position"),
                       ("truth.drift", "Slow non-periodic drift of the whole heart (part of the tracked position)")):
    for _a, _label in _AXIS.items():
        OUTPUTS[f"{_prefix}.{_a}"] = ("Real", "mm", f"{_what}, {_label}")
OUTPUTS["truth.ectopic"] = ("Boolean", "", "The current heartbeat is premature (ectopic)")
assert tuple(OUTPUTS) == OUTPUT_NAMES, "the FMU interface must list every plant output in order"


class HeartLanderPlant(DeclaredSlave):
    author = "HeartLander project"
    description = ("Physiological motion phantom (beating heart on a respiration slide) with the HeartLander "
                   "inchworm robot, its magnetic tracker, ventilator/ECG rate readouts and the operator's joystick, "
                   "with ground truth")
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.01)
    STATE_ATTRIBUTES = DeclaredSlave.STATE_ATTRIBUTES + ("plant",)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.params = PlantParameters()
        self.plant: Plant | None = None
        # Values by FMI name, read and written directly by the batched get/set (see DeclaredSlave).
        self.inputs = {"step_command": False}
        self.outputs = zeros({name: spec[0] for name, spec in OUTPUTS.items()})
        self.declare_parameters("params")
        self.declare("step_command", "Boolean", "input", "Step command: a rising edge starts a step if none is under way",
                     store="inputs")
        for name, (kind, unit, text) in OUTPUTS.items():
            self.declare(name, kind, "output", text, unit=unit, store="outputs")

    def start(self) -> None:
        self.plant = Plant(self.params, self.start_time)
        self.outputs = self.plant.outputs  # the core's own dict: the getters read it in place

    def step(self, current_time: float, step_size: float) -> bool:
        self.plant.step(step_size, self.inputs["step_command"])
        return True
