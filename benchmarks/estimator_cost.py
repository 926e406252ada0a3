"""Cost of one predict-plus-update step of the paper's configuration (44 states, 9 measurements).

Three implementations run the same model (the textbook one, TEXTBOOK) on the same recorded inputs, in one process,
interleaved round by round so that machine noise hits all alike:

  block    estimator_fmu.ekf.FourierEKF: per-axis blocks, scalar updates, structured F
  filterpy filterpy.kalman.ExtendedKalmanFilter.predict_update on the full matrices
  dense    estimator_fmu.dense.DenseEKF: the same textbook equations in plain numpy
  block adaptive  the default block filter on its costliest path: the tracker noise
           learned and both cycles timed by the positions (not compared: its own model)

Before timing, those three are checked to produce the same state. Prints a table and
writes JSON (default benchmarks/results/estimator_cost.json).

    python benchmarks/estimator_cost.py [--steps 1000] [--rounds 7] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimator_fmu.ekf import TWO_PI, FourierEKF, TurnModel
from estimator_fmu.parameters import EstimatorParameters
from plant_fmu.parameters import PlantParameters
from plant_fmu.plant import Plant

# The dense reference is test code, kept out of the shipped FMU.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from dense_ekf import DenseEKF, DenseModel

DT = 0.01


def record_inputs(steps: int) -> list[tuple]:
    """Tracker, rates and drive inputs of a stepping run of the plant."""
    # the oracle readout, as the dense test: a jump of an R-R readout fires the block filter's rate-change
    # detector, which the textbook filters do not have
    plant = Plant(PlantParameters(operator_step_interval=2.0, operator_start_time=0.5, operator_direct=True,
                                  ecg_oracle=True))
    o = plant.outputs
    inputs = []
    for _ in range(steps + 1):
        inputs.append(([o["tracker.x"], o["tracker.y"], o["tracker.z"]],  # as the FMU passes them
                       [o["tracker.qw"], o["tracker.qx"], o["tracker.qy"], o["tracker.qz"]],
                       [o["resp_rate"], o["heart_rate"]],
                       0.5 * (o["drive.vL"] + o["drive.vR"]), not o["suction.front"]))
        plant.step(DT, o["step_request"])
    return inputs


# The textbook EKF's model: w from the readouts alone, the nominal tracker variance.
TEXTBOOK = dict(rate_from_motion=False, noise_learning=False, aperiodic=False)  # the paper's model: no aperiodic component


def new_block(inputs, **settings) -> FourierEKF:
    position, quaternion, rates, _, _ = inputs[0]
    return FourierEKF(EstimatorParameters(**(settings or TEXTBOOK)), position, quaternion, rates)


def run_block(inputs) -> np.ndarray:
    ekf = new_block(inputs)
    for position, quaternion, rates, speed, free in inputs[1:]:
        ekf.predict(DT, speed, free)
        ekf.update_position(*ekf.position_innovation(position))
        ekf.update_quaternion(quaternion)
        ekf.update_rates(rates)
    return ekf.state_vector()


def run_adaptive(inputs) -> np.ndarray:
    """The default filter on its most costly path: the tracker variance learned, and both
    cycles timed by the positions (dF/dphi), as when the readouts are stopped."""
    ekf = new_block(inputs, ecg_rr_interval=True)
    for position, quaternion, rates, speed, free in inputs[1:]:
        ekf.predict(DT, speed, free)
        nu, S, MHt = ekf.position_innovation(position)
        ekf.learn_position_noise(nu, S, DT)
        ekf.update_position(nu, S, MHt)
        ekf.update_quaternion(quaternion)
        ekf.update_rates(rates, (False, True))
    return ekf.state_vector()


def run_dense(inputs) -> np.ndarray:
    dense = DenseEKF(new_block(inputs))
    for position, quaternion, rates, speed, free in inputs[1:]:
        dense.predict(DT, speed, free)
        dense.update(position, np.asarray(quaternion), np.asarray(rates))
    return dense.x


def run_filterpy(inputs) -> np.ndarray:
    block = new_block(inputs)
    model = DenseModel(block)
    kf = ExtendedKalmanFilter(dim_x=model.n, dim_z=9, dim_u=3)
    kf.x, kf.P, kf.F, kf.R = block.state_vector(), block.covariance(), model.F, model.R
    kf.B = model.B(DT)
    phi = list(block.phi)
    turn = TurnModel()
    for position, quaternion, rates, speed, free in inputs[1:]:
        kf.F = model.transition(turn.rotation(list(kf.x[model.q:model.q + 4]), speed * DT if free else 0.0))
        u = model.velocity(kf.x, speed, free)
        kf.Q = model.Q(kf.F @ kf.x + kf.B @ u, DT, speed, free, turn)
        omega = kf.x[model.omega:model.omega + 2]
        phi = [(p + w * DT) % TWO_PI for p, w in zip(phi, omega)]
        H = model.H(phi)
        z = model.measurement(kf.x, position, quaternion, rates)
        kf.predict_update(z, lambda x, H=H: H, lambda x, H=H: H @ x, u=u)
        kf.x[model.q:model.q + 4] /= np.linalg.norm(kf.x[model.q:model.q + 4])
    return kf.x


IMPLEMENTATIONS = {"block": run_block, "filterpy": run_filterpy, "dense": run_dense, "block adaptive": run_adaptive}
SAME_MODEL = ("block", "filterpy", "dense")  # run_adaptive's model differs: not compared


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--json", type=Path, default=Path(__file__).parent / "results" / "estimator_cost.json")
    args = parser.parse_args()

    inputs = record_inputs(args.steps)
    finals = {name: IMPLEMENTATIONS[name](inputs) for name in SAME_MODEL}
    agreement = {name: float(np.abs(x - finals["block"]).max()) for name, x in finals.items()}
    if max(agreement.values()) > 1e-6:
        raise SystemExit(f"implementations disagree: {agreement}")

    samples = {name: [] for name in IMPLEMENTATIONS}
    for _ in range(args.rounds):
        for name, run in IMPLEMENTATIONS.items():
            start = time.perf_counter()
            run(inputs)
            samples[name].append((time.perf_counter() - start) / args.steps * 1e6)
    median = {name: statistics.median(values) for name, values in samples.items()}
    ratio = {name: median[name] / median["filterpy"] for name in median}

    print(f"{'implementation':<16}{'us per step':>12}{'vs FilterPy':>13}{'max state diff':>16}")
    for name in IMPLEMENTATIONS:
        diff = f"{agreement[name]:>16.1e}" if name in agreement else f"{'(own model)':>16}"
        print(f"{name:<16}{median[name]:>12.1f}{ratio[name]:>13.3f}{diff}")
    result = dict(benchmark="estimator_cost", states=new_block(inputs).layout.state_size, measurements=9,
                  steps=args.steps, rounds=args.rounds, us_per_step=median, samples_us=samples,
                  ratio_to_filterpy=ratio, max_state_difference=agreement,
                  python=platform.python_version(), machine=platform.machine(),
                  cpus=os.cpu_count(), load_average=os.getloadavg()[0])  # the machine's load, which the times include
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
