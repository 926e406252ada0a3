"""The plant FMU's interface, declared once: its input and its outputs, in FMI order.

The core (`plant.Plant.outputs`), the FMU adapter and the model description take their
names from here; a new output is one entry below and its value in `Plant._sample`.
The parameters are declared with their ranges in `parameters.PlantParameters`.
"""
from __future__ import annotations

from fmu_common.interface import (
    QUATERNION,
    Variable,
    enumeration,
    enumeration_output,
    enumerations,
    names,
    output_variable,
    per_axis,
)

from .robot import GaitPhase

AXIS = {"x": "x (patient's left)", "y": "y (superior)", "z": "z (anterior)"}

# The gait phases (plant_fmu/robot.py), as the FMI Enumeration of `truth.gait_phase`.
GAIT_PHASE = enumeration("GaitPhase", GaitPhase, {
    GaitPhase.IDLE: "Both feet attached, no step under way",
    GaitPhase.RELEASE_FRONT: "Front suction off, the vacuum venting",
    GaitPhase.EXTEND: "The wires extend the front foot (the step onset is its start)",
    GaitPhase.ATTACH_FRONT: "Front suction on, until the front foot is attached",
    GaitPhase.RELEASE_BACK: "Back suction off, until the back foot is released",
    GaitPhase.RETRACT: "The wires retract, pulling the back foot after the front",
    GaitPhase.ATTACH_BACK: "Back suction on, until the back foot is attached: then the step is done",
})


def _quaternion(prefix: str, what: str) -> tuple[Variable, ...]:
    return tuple(output_variable(f"{prefix}{c}", "Real", "1", what.format(c=c)) for c in QUATERNION)


INPUTS: tuple[Variable, ...] = (
    Variable("step_command", "Boolean", "input",
             "Step command: a rising edge starts a step if none is under way", start=False),
)

OUTPUTS: tuple[Variable, ...] = (
    *(output_variable(f"tracker.{a}", "Real", "mm", f"Measured sensor position along {label}, with noise")
      for a, label in AXIS.items()),
    *_quaternion("tracker.q", "Measured orientation quaternion, {c} component "
                              "(scalar first, robot to tracker frame, qw >= 0)"),
    output_variable("resp_rate", "Real", "Hz", "Respiration rate set on the ventilator, as it displays it"),
    output_variable("heart_rate", "Real", "Hz", "Heart rate read from the ECG: 1 / the last completed R-R interval "
            "(with ecg.oracle, the current beat's true rate)"),
    output_variable("drive.vL", "Real", "mm/s", "Left drive-wire velocity (positive = extending)"),
    output_variable("drive.vR", "Real", "mm/s", "Right drive-wire velocity (positive = extending)"),
    output_variable("suction.front", "Boolean", "", "Front foot attached by suction"),
    output_variable("suction.back", "Boolean", "", "Back foot attached by suction"),
    output_variable("step_request", "Boolean", "",
            "The operator's step request, pending until the robot accepts a step command"),
    # the estimator's inputs, in its order: a host can pass them on in one batch
    output_variable("tracker.valid", "Boolean", "",
            "The tracker sample is new; false in a dropout, when the outputs hold the last sample"),
    output_variable("ventilator.valid", "Boolean", "",
            "The ventilator's readout is live; false once it stopped (resp_rate then holds)"),
    output_variable("ecg.valid", "Boolean", "", "The ECG's readout is live; false once it stopped (heart_rate then holds)"),
    output_variable("ecg.r_wave", "Boolean", "", "The ECG detected an R wave during the communication step that ends now"),
    output_variable("ecg.r_wave_valid", "Boolean", "",
            "The ECG's R-wave detection is live; false once it stopped (ecg.r_wave then stays false)"),
    output_variable("ventilator.inspiration", "Boolean", "",
            "The ventilator started a breath's inspiration during the communication step that ends now"),
    output_variable("ventilator.inspiration_valid", "Boolean", "",
            "The ventilator's inspiration events are live; false once they stopped"),
    *per_axis("truth.E", "True front-foot location on the stationary heart", "mm", AXIS),
    *per_axis("truth.F", "True (noiseless) sensor position", "mm", AXIS),
    *per_axis("truth.R", "True respiratory displacement", "mm", AXIS),
    *per_axis("truth.C", "True cardiac displacement", "mm", AXIS),
    *_quaternion("truth.q", "True orientation quaternion, {c} component"),
    output_variable("truth.resp_phase", "Real", "1", "True respiration phase of the ventilator's cycle: 0 where it starts "
            "inspiration (end-expiration), 0..1 inspiration, -1..0 expiration"),
    output_variable("truth.cardiac_phase", "Real", "1", "True cardiac phase: 0 at end-diastole (the R wave plus the "
            "electromechanical delay), the fraction of the beat since; systole ends at 0.42 at the set rate"),
    output_variable("truth.motion_resp_phase", "Real", "1", "Shechter respiration phase of the y motion itself at the "
            "robot's location: 0 at its own end-expiration"),
    output_variable("truth.motion_cardiac_phase", "Real", "1", "Shechter cardiac phase of the y motion itself at the "
            "robot's location: 0 where its own contraction starts, the fraction of the beat since"),
    output_variable("truth.resp_rate", "Real", "Hz", "True respiration rate of the current cycle"),
    output_variable("truth.heart_rate", "Real", "Hz", "True heart rate of the current beat"),
    output_variable("truth.r_wave", "Boolean", "", "An R wave occurred during the communication step that ends now "
            "(detected or not)"),
    output_variable("truth.inspiration", "Boolean", "", "A breath's inspiration started during the communication step "
            "that ends now (reported or not)"),
    output_variable("truth.stepping", "Boolean", "",
            "A step is under way (from the accepted command until the back foot is attached)"),
    output_variable("truth.slipping", "Boolean", "", "The front foot is slipping"),
    output_variable("truth.step_count", "Integer", "", "Number of steps completed"),
    enumeration_output("truth.gait_phase", GAIT_PHASE, "Gait phase of the inchworm step (the GaitPhase items)"),
    output_variable("truth.dropout", "Boolean", "", "A tracker dropout is under way"),
    output_variable("truth.outlier", "Boolean", "", "The tracker position is an injected outlier"),
    output_variable("truth.q_glitch", "Boolean", "", "The tracker quaternion is an injected glitch (sign-flipped or non-unit)"),
    *per_axis("truth.distortion", "Magnetic distortion of the tracker position: the injected drift plus the "
              "field bias", "mm", AXIS),
    *per_axis("truth.drift", "Slow non-periodic drift of the whole heart (part of the tracked position)", "mm", AXIS),
    output_variable("truth.ectopic", "Boolean", "", "The current heartbeat is premature (ectopic)"),
)

OUTPUT_NAMES = names(OUTPUTS)
ENUMERATIONS = enumerations(OUTPUTS)  # {variable name: Enumeration}: the model description declares their types
