"""The estimator FMU's interface, declared once: its inputs and outputs, in FMI order.

The core (`estimator.Estimator`), the FMU adapter and the model description take their
names from here. The inputs carry the plant outputs of the same names (a host connects
them by name), in the plant's order so that a host can pass them on in one batch. The
parameters are declared with their ranges in `parameters.EstimatorParameters`.
"""
from __future__ import annotations

from fmu_common.interface import (
    QUATERNION,
    Variable,
    enumeration,
    enumeration_output,
    enumerations,
    input_variable,
    names,
    output_variable,
    per_axis,
    starts,
)

from .status import DESCRIPTIONS, Status

# The estimator's status codes (status.py), as the FMI Enumeration of `status`.
STATUS = enumeration("Status", Status, DESCRIPTIONS)

AXIS = {"x": "x", "y": "y (superior)", "z": "z (anterior)"}


INPUTS: tuple[Variable, ...] = (
    *(input_variable(f"tracker.{a}", "Real", "mm", 0.0, f"Tracker position along {label}") for a, label in AXIS.items()),
    # zero: "not yet measured"
    *(input_variable(f"tracker.q{c}", "Real", "1", 0.0,
             f"Tracker orientation quaternion, {c} component (scalar first, robot to tracker frame)")
      for c in QUATERNION),
    input_variable("resp_rate", "Real", "Hz", 0.25, "Respiration rate from the ventilator"),
    input_variable("heart_rate", "Real", "Hz", 1.16, "Heart rate from the ECG"),
    input_variable("drive.vL", "Real", "mm/s", 0.0, "Left drive-wire velocity"),
    input_variable("drive.vR", "Real", "mm/s", 0.0, "Right drive-wire velocity"),
    input_variable("suction.front", "Boolean", "", True, "Front foot attached: while false the drive wires move E (eq. 5)"),
    input_variable("suction.back", "Boolean", "", True, "Back foot attached"),
    input_variable("step_request", "Boolean", "", False, "The operator's step request"),
    input_variable("tracker.valid", "Boolean", "", True, "The tracker sample is new and usable (false: the filter coasts)"),
    input_variable("ventilator.valid", "Boolean", "", True, "The respiration-rate readout is live (false: it is not used)"),
    input_variable("ecg.valid", "Boolean", "", True, "The heart-rate readout is live (false: it is not used)"),
    input_variable("ecg.r_wave", "Boolean", "", False,
           "The ECG detected an R wave during the communication step that ends now (the event is its rising edge)"),
    input_variable("ecg.r_wave_valid", "Boolean", "", False, "The ECG's R-wave detection is live (false: ecg.r_wave is not used)"),
    input_variable("ventilator.inspiration", "Boolean", "", False,
           "The ventilator started a breath's inspiration (end-expiration) during the communication step that ends now"),
    input_variable("ventilator.inspiration_valid", "Boolean", "", False,
           "The ventilator's inspiration events are live (false: ventilator.inspiration is not used)"),
)

OUTPUTS: tuple[Variable, ...] = (
    *per_axis("E", "Robot position on the stationary heart", "mm", AXIS),
    *per_axis("F", "Estimated current position E + R + C", "mm", AXIS),
    *per_axis("R", "Reconstructed respiratory motion (eq. 2)", "mm", AXIS),
    *per_axis("C", "Reconstructed cardiac motion (eq. 3), with the aperiodic component D where it is modelled (F = E + R + C)", "mm", AXIS),
    *per_axis("Edot", "Robot velocity from the drive wires (eq. 5)", "mm/s", AXIS),
    *(output_variable(f"q.{c}", "Real", "1", f"Estimated orientation quaternion, {c} component") for c in QUATERNION),
    *per_axis("F_ahead", "Position F predicted prediction.horizon seconds ahead (latency compensation)", "mm", AXIS),
    output_variable("resp_phase", "Real", "1",
            "Estimated respiration phase: -1..0 expiration, 0..1 inspiration, 0 = end-expiration"),
    output_variable("cardiac_phase", "Real", "1",
            "Estimated cardiac phase: 0 = end-diastole, systole 0..0.42, diastole 0.42..1"),
    output_variable("resp_rate_est", "Real", "Hz", "Estimated respiration rate"),
    output_variable("heart_rate_est", "Real", "Hz",
            "Estimated heart rate: while the R waves time the heart (the beat clock) and the readout is an R-R "
            "interval (ecg.rr_interval), the rate of the beat cardiac_phase is in; else the filter's cardiac frequency"),
    output_variable("step_permitted", "Boolean", "", "A step commanded now would start inside both phase windows"),
    output_variable("step_command", "Boolean", "", "Step command to the robot: the request, passed once permitted"),
    enumeration_output("status", STATUS, "What the estimator is doing; when several apply, the highest value "
                       "(the Status items)"),
    output_variable("resp_phase_from_ventilator", "Boolean", "",
            "resp_phase is tied to the ventilator's inspiration (false: the Shechter phase of the motion)"),
    output_variable("cardiac_phase_from_ecg", "Boolean", "",
            "cardiac_phase is tied to the ECG's R wave (false: the Shechter phase of the motion)"),
    # the standard deviations of the outputs above, from the filter's covariance (estimator_fmu.uncertainty)
    *per_axis("E_std", "Standard deviation of E (its covariance, and uncertainty.drift)", "mm", AXIS),
    *per_axis("F_std", "Standard deviation of F (its covariance and the learned model error)", "mm", AXIS),
    *per_axis("F_ahead_std", "Standard deviation of F_ahead (its covariance over the horizon and the learned model error)",
              "mm", AXIS),
    *per_axis("F_ahead_predictive_std", "Standard deviation of the tracker position prediction.horizon ahead about "
              "F_ahead (F_ahead's error and the tracker's noise, learned from the positions F_ahead predicted)", "mm", AXIS),
    output_variable("resp_phase_std", "Real", "1", "Standard deviation of the respiration cycle fraction behind resp_phase"),
    output_variable("cardiac_phase_std", "Real", "1", "Standard deviation of cardiac_phase, a fraction of a cycle"),
    output_variable("resp_rate_std", "Real", "Hz", "Standard deviation of resp_rate_est"),
    output_variable("heart_rate_std", "Real", "Hz", "Standard deviation of heart_rate_est"),
)

INPUT_NAMES = names(INPUTS)
INPUT_STARTS = starts(INPUTS)
# The patient's events: a source without them leaves these unconnected, at their start values
# (no events: the phases are the motion's own, and the flags say so).
EVENT_INPUTS = ("ecg.r_wave", "ecg.r_wave_valid", "ventilator.inspiration", "ventilator.inspiration_valid")
OUTPUT_NAMES = names(OUTPUTS)
ENUMERATIONS = enumerations(OUTPUTS)  # {variable name: Enumeration}: the model description declares their types
