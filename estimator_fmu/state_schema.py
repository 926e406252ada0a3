"""What the estimator FMU's state saves of each object (fmu_common.state): every attribute, by name.

`always`: set by the constructor; `later`: set on first use (for Layout, its cached
properties). A new attribute of one of these classes must be added here: saving a state
refuses an object with an attribute its schema does not list (tests/test_state_format.py
checks every class against running objects).
"""
from __future__ import annotations

from estimator_fmu.beat_clock import BeatClock
from estimator_fmu.blocks import VIEWS, AxisBlocks, FrequencyBlock, QuaternionBlock
from estimator_fmu.cycles import Cycle
from estimator_fmu.disturbance import DisturbanceDetector, TurnDetector
from estimator_fmu.ekf import FourierEKF, TurnModel
from estimator_fmu.estimator import Estimator
from estimator_fmu.innovation import InnovationMonitor
from estimator_fmu.layout import ROW_VIEWS, Layout, Regressor
from estimator_fmu.parameters import EstimatorParameters
from estimator_fmu.physiology import PhaseOffset
from estimator_fmu.rate_search import RateSearch
from estimator_fmu.status import Status
from estimator_fmu.stopped_readouts import StoppedReadouts
from estimator_fmu.synchronizer import Arc, Synchronizer
from fmu_common.state import Registry, Schema

SCHEMAS = (
    Schema(Estimator, ("params", "ekf", "synchronizer", "detector", "turn_detector", "_resp_offset", "offsets", "beat",
                       "phase_variance", "clock_runs", "stopped_readouts",
                       "converged", "held_E", "rejected_for", "unseen_for", "status", "outputs")),
    Schema(FourierEKF, ("params", "layout", "regressor", "phi", "axes", "_process_unit", "_process_dt", "_process",
                        "_coefficients", "frequencies", "quaternion", "turn", "H", "readout",
                        "readout_at",
                        "track_phase", "_phase_noise", "_phase_process", "_dt", "position_variance",
                        "quaternion_variance", "rate_variances", "learn_noise", "_noise_rate", "_noise_samples",
                        "y", "S", "mahalanobis")),
    Schema(AxisBlocks, ("M", "moving", *VIEWS)),
    Schema(FrequencyBlock, ("omega", "P", "phase_variance", "cross", "threshold",
                            "readout_time_constant", "monitors", "readout_excess", "phase_diffusion",
                            "diffusion_time_constant", "_phase_mean", "_noise_mean", "_excess", "_excess_square",
                            "live", "tracking", "lagging")),
    Schema(BeatClock, ("delay", "lengths", "since", "last_length", "predicted", "spread", "last_level", "valid")),
    Schema(PhaseOffset, ("weight", "mean", "events", "since", "last_level", "moved")),
    Schema(QuaternionBlock, ("q", "p")),
    Schema(TurnModel, ("per_mm", "learned", "_start", "_travel")),
    Schema(DisturbanceDetector, ("monitor", "threshold", "inflation", "statistic")),
    Schema(TurnDetector, ("monitor",)),
    Schema(InnovationMonitor, ("time_constant", "mean", "_weights")),
    Schema(Layout, ("respiration", "cardiac"), later=("hr", "hc", "block_size", "respiration_slots", "cardiac_slots")),
    Schema(Regressor, ("mask", "harmonics", "offset", "harmonics_by_cycle", "offsets", "weights", "phases",
                       "angles", *ROW_VIEWS)),
    Schema(RateSearch, ("harmonics", "dt", "running"),
           later=("frequency", "grid", "window", "_basis", "_turns", "_buffer", "_count", "_since", "_every")),
    Schema(StoppedReadouts, ("searches", "_suspected", "_templates", "_E", "timed")),
    Schema(Synchronizer, ("respiration", "cardiac", "onset_delay", "enabled", "waiting")),
    Schema(Arc, ("start", "length")),
    Schema(EstimatorParameters, tuple(EstimatorParameters.__dataclass_fields__)),
)

REGISTRY = Registry(SCHEMAS, enums=(Status, Cycle))
