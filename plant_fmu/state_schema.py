"""What the plant FMU's state saves of each object (fmu_common.state): every attribute, by name.

`always`: set by the constructor; `later`: set on first use. A new attribute of one of these
classes must be added here: saving a state refuses an object with an attribute its schema
does not list (tests/test_state_format.py checks every class against running objects).
"""
from __future__ import annotations

from fmu_common.state import Registry, Schema
from plant_fmu.cycles import CycleClock
from plant_fmu.drift import Drift
from plant_fmu.faults import TrackerFaults
from plant_fmu.heartbeat import Heartbeat
from plant_fmu.joystick import Joystick
from plant_fmu.monitors import ECG, EventDetector, Ventilator
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant
from plant_fmu.respiration import RespiratoryMotion
from plant_fmu.robot import GaitPhase, Robot
from plant_fmu.sensors import NoiseStream, RateReadout, Tracker
from plant_fmu.surface import Ellipsoid
from plant_fmu.template import TemplateHeartbeat
from plant_fmu.tracker_noise import FieldBias, StudentStream

SCHEMAS = (
    Schema(Plant, ("params", "time", "respiration", "cardiac", "heartbeat", "surface", "motion", "drift",
                   "_moving_heart", "robot", "joystick", "tracker", "ventilator", "ecg", "faults", "_rates_change",
                   "last_command", "outputs", "_pose_moves"),
           later=("_pose", "_quaternion", "_local", "_resp_offsets")),
    Schema(CycleClock, ("base_frequency", "variability", "correlation", "_deviation", "ectopic_probability",
                        "ectopic", "_pause", "rng", "factor", "frequency", "cycle_frequency", "fraction", "cycles",
                        "event_lead", "announced", "_locked", "events")),
    Schema(Drift, ("sigma", "time_constant", "noise", "value", "_dt"), later=("_decay", "_spread")),
    Schema(TrackerFaults, ("p", "active", "draws", "glitches", "held", "dropout", "outlier", "glitch", "distortion")),
    Schema(Heartbeat, ("coefficients", "_cosine_terms", "_sine_terms")),
    Schema(Joystick, ("interval", "limit", "jitter", "rng", "next_request", "pending", "requests")),
    Schema(RespiratoryMotion, ("amplitude_y", "travel_x", "travel_z", "rotation", "center")),
    Schema(Robot, ("surface", "location", "normal", "heading", "extension", "wire_spacing", "durations",
                   "slip_times", "slip_distance", "slip_duration", "slip_direction", "phase", "phase_left",
                   "step_count", "onsets", "slipping", "moves")),
    Schema(NoiseStream, ("rng", "width", "_block", "_next")),
    Schema(Tracker, ("position_noise", "orientation_noise", "noise", "heavy_tails", "field", "bias")),
    Schema(RateReadout, ("noise_std", "noise", "stop_time", "value", "valid")),
    Schema(StudentStream, ("rng", "dof", "scale", "_block", "_next")),
    Schema(FieldBias, ("directions", "phases", "weight")),
    Schema(EventDetector, ("rng", "miss", "extra", "stop_time", "scheduled", "valid")),
    Schema(ECG, ("detector", "readout", "oracle", "last_r_wave", "interval_rate", "r_wave", "heart_rate", "valid")),
    Schema(Ventilator, ("detector", "readout", "inspiration", "resp_rate")),
    Schema(TemplateHeartbeat, ("scale",)),
    Schema(Ellipsoid, ("center", "radii")),
    Schema(PlantParameters, tuple(PlantParameters.__dataclass_fields__)),
)

REGISTRY = Registry(SCHEMAS, enums=(GaitPhase,))
