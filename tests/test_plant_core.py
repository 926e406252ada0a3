"""Unit tests of the plant's numpy core against hand-derived cases."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fmu_common.phase import respiration_phase
from fmu_common.quaternion import from_matrix
from plant_fmu.cycles import CycleClock, respiration_displacement
from plant_fmu.heartbeat import Heartbeat
from plant_fmu.joystick import Joystick
from plant_fmu.parameters import PlantParameters
from plant_fmu.robot import GaitPhase, Robot
from plant_fmu.surface import Ellipsoid, frame_matrix, tangent_heading


def rotation_matrix(axis, angle: float) -> np.ndarray:
    """Rodrigues' formula, written out independently of plant_fmu.surface."""
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * skew @ skew


# --- respiration phase and displacement ---------------------------------------------------------

@pytest.mark.parametrize("fraction, expected", [
    (0.0, 0.0),       # end-expiration
    (0.25, 0.5),      # mid-inspiration
    (0.4999, 0.9998),
    (0.5, -1.0),      # end-inspiration
    (0.75, -0.5),     # mid-expiration
    (0.9999, -0.0002),
])
def test_respiration_phase_ratio_1(fraction, expected):
    assert respiration_phase(fraction, 1.0) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("fraction, expected", [
    (0.0, 0.0),
    (1 / 6, 0.5),     # inspiration takes 1/3 of the cycle at 1:2
    (1 / 3, -1.0),
    (2 / 3, -0.5),    # expiration takes the other 2/3
    (0.9, -0.15),
])
def test_respiration_phase_ratio_half(fraction, expected):
    assert respiration_phase(fraction, 0.5) == pytest.approx(expected, abs=1e-12)


def test_respiration_phase_stays_in_half_open_range():
    fractions = np.linspace(0.0, 1.0, 10001, endpoint=False)
    for ratio in (0.1, 0.5, 1.0, 3.0, 10.0):
        phases = np.array([respiration_phase(f, ratio) for f in fractions])
        assert phases.min() == pytest.approx(-1.0, abs=1e-3) and phases.max() < 1.0, f"ratio {ratio}"
        inspiration = np.mean(phases >= 0.0)
        assert inspiration == pytest.approx(ratio / (1 + ratio), abs=2e-4), f"ratio {ratio}"


@pytest.mark.parametrize("theta, expected", [(0.0, 2.0), (1.0, -2.0), (-1.0, -2.0), (0.5, 0.0), (-0.5, 0.0),
                                             (1 / 3, 1.0), (-2 / 3, -1.0)])
def test_respiration_displacement_values(theta, expected):
    assert respiration_displacement(theta, 4.0) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_respiration_displacement_has_zero_mean_over_a_cycle(ratio):
    fractions = (np.arange(20000) + 0.5) / 20000
    wave = np.array([respiration_displacement(respiration_phase(f, ratio), 6.0) for f in fractions])
    assert abs(wave.mean()) < 1e-6 and wave.max() == pytest.approx(3.0, abs=1e-6)
    assert wave.min() == pytest.approx(-3.0, abs=1e-3)


def test_respiration_at_ratio_1_is_a_single_cosine():
    fractions = np.linspace(0.0, 1.0, 101, endpoint=False)
    wave = [respiration_displacement(respiration_phase(f, 1.0), 4.0) for f in fractions]
    np.testing.assert_allclose(wave, 2.0 * np.cos(2 * np.pi * fractions), atol=1e-12)


# --- cycle clocks ------------------------------------------------------------------------------

def test_cycle_clock_wraps_and_counts_cycles():
    clock = CycleClock(0.5, 0.0, np.random.default_rng(0))
    clock.advance(1.5)
    assert clock.fraction == pytest.approx(0.75) and clock.cycles == 0
    clock.advance(0.5)
    assert clock.fraction == pytest.approx(0.0, abs=1e-12) and clock.cycles == 1
    clock.advance(4.6)  # two more whole cycles and 0.3 of one, in a single step
    assert clock.fraction == pytest.approx(0.3) and clock.cycles == 3


def test_cycle_clock_start_fraction_wraps():
    assert CycleClock(1.0, 0.0, np.random.default_rng(0), start_fraction=1.25).fraction == pytest.approx(0.25)


def test_cycle_clock_without_variability_keeps_its_rate():
    clock = CycleClock(1.16, 0.0, np.random.default_rng(0))
    for _ in range(1000):
        clock.advance(0.01)
    assert clock.frequency == 1.16 and clock.cycles == 11
    assert clock.fraction == pytest.approx(11.6 - 11, abs=1e-9)


def drawn_frequencies(seed: int, variability: float = 0.1, cycles: int = 50) -> list[float]:
    clock = CycleClock(1.0, variability, np.random.default_rng(seed))
    seen = []
    while clock.cycles < cycles:
        clock.advance(0.01)
        if clock.frequency not in seen[-1:]:
            seen.append(clock.frequency)
    return seen


def test_cycle_clock_variability_draws_a_rate_per_cycle_reproducibly():
    first = drawn_frequencies(7)
    assert first == drawn_frequencies(7), "the same seed must give the same rates"
    assert first != drawn_frequencies(8)
    assert len(first) >= 45, "a new rate for (almost) every cycle"
    rates = np.array(first[1:])
    assert 0.06 < rates.std() < 0.14 and abs(rates.mean() - 1.0) < 0.05


def test_cycle_clock_rate_is_clipped_to_half_and_one_and_a_half():
    rates = np.array(drawn_frequencies(3, variability=3.0, cycles=200)[1:])
    assert rates.min() == pytest.approx(0.5) and rates.max() == pytest.approx(1.5)


def test_cycle_clock_carries_leftover_time_at_the_new_rate():
    clock = CycleClock(1.0, 0.2, np.random.default_rng(11))
    clock.advance(0.9)
    clock.advance(0.2)  # 0.1 s finishes the first cycle, 0.1 s runs at the newly drawn rate
    assert clock.cycles == 1 and clock.frequency != 1.0
    assert clock.fraction == pytest.approx(0.1 * clock.frequency, rel=1e-9)


# --- heartbeat ---------------------------------------------------------------------------------

def test_heartbeat_y_at_reference_point_has_set_peak_to_peak_and_peaks_at_phase_zero():
    beat = Heartbeat(2.0)
    gains = beat.gains(np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(gains, 1.0)
    phases = np.linspace(0.0, 1.0, 2000, endpoint=False)
    y = np.array([beat.displacement(p, 0.0, gains)[1] for p in phases])
    assert np.ptp(y) == pytest.approx(2.0, rel=1e-3)
    c, s = 2 * np.mean(y * np.cos(2 * np.pi * phases)), 2 * np.mean(y * np.sin(2 * np.pi * phases))
    assert abs(math.atan2(s, c)) < 1e-9 and c > 0
    # the second harmonic carries 45..55 % of the first
    c2, s2 = 2 * np.mean(y * np.cos(4 * np.pi * phases)), 2 * np.mean(y * np.sin(4 * np.pi * phases))
    assert 0.45 <= math.hypot(c2, s2) / math.hypot(c, s) <= 0.55


# --- surface -----------------------------------------------------------------------------------

def test_ellipsoid_point_project_normalized():
    surface = Ellipsoid(np.array([10.0, -20.0, 80.0]), np.array([35.0, 45.0, 30.0]))
    np.testing.assert_allclose(surface.point(0.0, 0.0), [10.0, -20.0, 110.0])
    np.testing.assert_allclose(surface.point(math.pi / 2, 0.0), [45.0, -20.0, 80.0], atol=1e-12)
    np.testing.assert_allclose(surface.point(0.0, math.pi / 2), [10.0, 25.0, 80.0], atol=1e-12)
    p = surface.point(0.7, -0.3)
    assert np.linalg.norm(surface.normalized(p)) == pytest.approx(1.0)
    np.testing.assert_allclose(surface.project(p), p)
    # projection is radial from the centre: a point off the surface lands on the same ray
    outside = surface.center + 1.7 * (p - surface.center)
    np.testing.assert_allclose(surface.project(outside), p)


def test_ellipsoid_normal_is_the_gradient_direction():
    surface = Ellipsoid(np.zeros(3), np.array([35.0, 45.0, 30.0]))
    np.testing.assert_allclose(surface.normal(np.array([0.0, 0.0, 30.0])), [0.0, 0.0, 1.0])
    np.testing.assert_allclose(surface.normal(np.array([-35.0, 0.0, 0.0])), [-1.0, 0.0, 0.0])
    p = surface.point(0.4, 0.5)
    n = surface.normal(p)
    # perpendicular to two tangent directions of the surface at p
    for da, de in ((1e-6, 0.0), (0.0, 1e-6)):
        tangent = surface.point(0.4 + da, 0.5 + de) - p
        assert abs(n @ tangent) / np.linalg.norm(tangent) < 1e-5


@pytest.mark.parametrize("azimuth, elevation", [(0.0, 0.0), (0.9, 0.2), (-2.5, -1.1), (3.0, 1.3)])
def test_normal_on_a_sphere_is_radial(azimuth, elevation):
    center = np.array([1.0, -2.0, 3.0])
    sphere = Ellipsoid(center, np.full(3, 25.0))
    p = sphere.point(azimuth, elevation)
    np.testing.assert_allclose(sphere.normal(p), (p - center) / 25.0, atol=1e-12)


def test_tangent_heading_is_unit_and_tangent():
    n = np.array([0.0, 0.6, 0.8])
    h = tangent_heading(n, np.array([1.0, 1.0, 0.0]))
    assert np.linalg.norm(h) == pytest.approx(1.0) and h @ n == pytest.approx(0.0, abs=1e-12)


# --- quaternions -------------------------------------------------------------------------------

@pytest.mark.parametrize("axis, angle", [
    ([0, 0, 1], math.radians(30)),
    ([1, 2, 3], 0.7),
    ([1, 0, 0], 3.0),    # near-pi rotations exercise each of Shepperd's branches
    ([0, 1, 0], 3.0),
    ([0, 0, 1], 3.1),
    ([1, -1, 0.5], -2.9),
    ([0.3, 0.1, -1], 0.0),
])
def test_from_matrix_matches_axis_angle(axis, angle):
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    expected = np.concatenate(([math.cos(angle / 2)], math.sin(angle / 2) * k))
    expected = expected if expected[0] >= 0 else -expected
    q = from_matrix(rotation_matrix(k, angle))
    np.testing.assert_allclose(q, expected, atol=1e-12)
    assert q[0] >= 0.0


def test_quaternion_round_trips_to_the_matrix():
    rng = np.random.default_rng(5)
    for _ in range(50):
        r = rotation_matrix(rng.standard_normal(3), rng.uniform(-math.pi, math.pi))
        w, x, y, z = from_matrix(r)
        back = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ])
        np.testing.assert_allclose(back, r, atol=1e-12)


def test_frame_matrix_is_right_handed_with_x_heading_and_z_normal():
    heading, normal = np.array([math.cos(0.5), math.sin(0.5), 0.0]), np.array([0.0, 0.0, 1.0])
    r = frame_matrix(heading, normal)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r[:, 0], heading)
    np.testing.assert_allclose(r[:, 2], normal)


# --- robot gait --------------------------------------------------------------------------------

DURATIONS = {GaitPhase.RELEASE_FRONT: 0.1, GaitPhase.EXTEND: 0.5, GaitPhase.ATTACH_FRONT: 0.2,
             GaitPhase.RELEASE_BACK: 0.3, GaitPhase.RETRACT: 0.4, GaitPhase.ATTACH_BACK: 0.15}
NO_SLIP = ((), 3.0, 0.25, 180.0)


def make_robot(radius: float = 30.0, step_length: float = 8.0, turn_angle: float = 0.0,
               durations=None, slip=NO_SLIP) -> Robot:
    surface = Ellipsoid(np.zeros(3), np.full(3, radius))
    return Robot(surface, np.array([0.0, 0.0, radius]), np.array([1.0, 0.0, 0.0]), step_length,
                 turn_angle, 6.0, dict(durations or DURATIONS), slip)


def gait_timeline(robot: Robot, stop: float, dt: float = 0.001, command_at: float = 0.0):
    """(time, phase) after each tick, commanding a single step at `command_at`."""
    t, timeline = 0.0, []
    for i in range(int(round(stop / dt))):
        if abs(t - command_at) < dt / 2:
            assert robot.command()
        robot.advance(t, dt)
        t = (i + 1) * dt
        timeline.append((t, robot.phase))
    return timeline


def test_gait_runs_through_the_phases_with_their_durations():
    robot = make_robot()
    timeline = gait_timeline(robot, 2.0)
    phases = [p for _, p in timeline]
    order = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    assert order == [GaitPhase.RELEASE_FRONT, GaitPhase.EXTEND, GaitPhase.ATTACH_FRONT,
                     GaitPhase.RELEASE_BACK, GaitPhase.RETRACT, GaitPhase.ATTACH_BACK, GaitPhase.IDLE]
    for phase, duration in DURATIONS.items():
        assert sum(p == phase for p in phases) * 0.001 == pytest.approx(duration, abs=1.5e-3), phase.name
    assert robot.step_count == 1 and robot.onsets == 1 and robot.idle


def test_step_count_increments_only_when_the_back_foot_has_attached():
    robot = make_robot()
    for _, phase in gait_timeline(robot, 1.64):
        if phase != GaitPhase.IDLE:
            assert robot.step_count == 0
    assert robot.step_count == 0 and robot.phase == GaitPhase.ATTACH_BACK
    robot.advance(1.64, 0.02)
    assert robot.step_count == 1 and robot.idle


def test_command_is_refused_while_a_step_is_under_way():
    robot = make_robot()
    assert robot.command()
    robot.advance(0.0, 0.3)
    assert not robot.command()
    assert robot.phase == GaitPhase.EXTEND


def test_zero_length_phases_pass_at_once():
    durations = dict(DURATIONS)
    durations.update({GaitPhase.RELEASE_FRONT: 0.0, GaitPhase.ATTACH_FRONT: 0.0,
                      GaitPhase.RELEASE_BACK: 0.0, GaitPhase.ATTACH_BACK: 0.0})
    robot = make_robot(durations=durations)
    robot.command()
    robot.advance(0.0, 0.5)  # the whole extension, then straight on to the retraction
    assert robot.phase == GaitPhase.RETRACT and robot.onsets == 1
    robot.advance(0.5, 0.4)
    assert robot.idle and robot.step_count == 1


def test_wire_velocities_extend_then_retract_by_the_step_length():
    robot = make_robot(step_length=8.0)
    travelled = {GaitPhase.EXTEND: 0.0, GaitPhase.RETRACT: 0.0}
    robot.command()
    t, dt = 0.0, 0.001
    while t < 2.0:
        v_left, v_right = robot.wire_velocities()
        if robot.phase in travelled:
            travelled[robot.phase] += 0.5 * (v_left + v_right) * dt
        else:
            assert v_left == v_right == 0.0
        robot.advance(t, dt)
        t += dt
    assert travelled[GaitPhase.EXTEND] == pytest.approx(8.0, abs=1e-6)
    assert travelled[GaitPhase.RETRACT] == pytest.approx(-8.0, abs=1e-6)


def test_only_the_extension_moves_the_front_foot_by_the_step_length():
    robot = make_robot(radius=30.0, step_length=8.0)
    positions = {}
    t, dt = 0.0, 0.001
    robot.command()
    while t < 2.0:
        positions.setdefault(robot.phase, []).append(robot.location.copy())
        robot.advance(t, dt)
        t += dt
    for phase in (GaitPhase.RELEASE_FRONT, GaitPhase.ATTACH_FRONT, GaitPhase.RELEASE_BACK,
                  GaitPhase.RETRACT, GaitPhase.ATTACH_BACK):
        spread = np.ptp(np.array(positions[phase]), axis=0).max()
        assert spread == 0.0, f"{phase.name} moved the front foot by {spread}"
    start, end = positions[GaitPhase.RELEASE_FRONT][0], robot.location
    # an 8 mm arc on a 30 mm sphere: chord = 2 R sin(s / 2R)
    assert np.linalg.norm(end - start) == pytest.approx(60.0 * math.sin(8.0 / 60.0), abs=1e-3)
    assert np.linalg.norm(end) == pytest.approx(30.0)
    assert abs(end[1]) < 1e-9 and end[0] > 0, "the foot moves along the heading (+x)"


def heading_after_steps(turn_deg: float, steps: int) -> np.ndarray:
    robot = make_robot(radius=1e7, turn_angle=math.radians(turn_deg))  # a flat surface
    t = 0.0
    for _ in range(steps):
        robot.command()
        while True:
            robot.advance(t, 0.01)
            t += 0.01
            if robot.idle:
                break
    return robot.heading


@pytest.mark.parametrize("turn_deg", [10.0, -7.5])
def test_turn_angle_changes_the_heading_by_the_set_angle_per_step(turn_deg):
    for steps in (1, 3):
        h = heading_after_steps(turn_deg, steps)
        angle = math.degrees(math.atan2(h[1], h[0]))  # positive = toward +y, the robot's left
        assert angle == pytest.approx(turn_deg * steps, abs=1e-3), f"after {steps} steps"


def test_scripted_slip_moves_the_foot_backward_by_the_slip_distance():
    robot = make_robot(radius=30.0, slip=((1.0,), 3.0, 0.25, 180.0))
    start, t, slipping = robot.location.copy(), 0.0, []
    for i in range(200):
        robot.advance(t, 0.01)
        t = (i + 1) * 0.01
        slipping.append((round(t, 2), robot.slipping))
    moved = robot.location - start
    assert np.linalg.norm(moved) == pytest.approx(60.0 * math.sin(3.0 / 60.0), abs=1e-3)
    assert moved[0] < 0 and abs(moved[1]) < 1e-9
    assert [t for t, s in slipping if s] == pytest.approx(list(np.round(np.arange(1.0, 1.25, 0.01), 2)))
    assert robot.step_count == 0 and robot.idle


# --- joystick ----------------------------------------------------------------------------------

def test_joystick_with_zero_interval_never_requests():
    stick = Joystick(0.0, 1.0, 0.0, np.random.default_rng(0))
    for t in np.arange(0.0, 100.0, 0.5):
        stick.update(t)
    assert not stick.pending and stick.requests == 0


def test_joystick_requests_at_start_time_and_waits_until_served():
    stick = Joystick(3.0, 2.0, 0.0, np.random.default_rng(0))
    stick.update(1.99)
    assert not stick.pending
    stick.update(2.0)
    assert stick.pending and stick.requests == 1
    stick.update(7.0)  # not served: still the one request
    assert stick.pending and stick.requests == 1
    stick.served(7.5)
    assert not stick.pending
    stick.update(10.49)
    assert not stick.pending
    stick.update(10.5)  # interval after the serving time
    assert stick.pending and stick.requests == 2


def test_joystick_jitter_is_reproducible_with_the_seed():
    def gaps(seed):
        stick = Joystick(3.0, 0.0, 0.5, np.random.default_rng(seed))
        out = []
        for t in range(20):
            stick.served(float(t))
            out.append(stick.next_request - t)
        return np.array(out)

    assert np.array_equal(gaps(4), gaps(4))
    assert not np.array_equal(gaps(4), gaps(5))
    assert 0.2 < gaps(4).std() < 0.9 and np.all(gaps(4) >= 0.0)


# --- parameters --------------------------------------------------------------------------------

def test_default_parameters_are_valid():
    PlantParameters().validate()


BAD_VALUES = [
    (dict(respiration_frequency=-0.25), "respiration.frequency"),
    (dict(respiration_frequency=0.0), "respiration.frequency"),    # open lower bound
    (dict(cardiac_frequency=9.0), "cardiac.frequency"),
    (dict(tracker_position_noise_x=-0.1), "tracker.position_noise.x"),
    (dict(tracker_orientation_noise=float("nan")), "tracker.orientation_noise"),
    (dict(respiration_ie_ratio=0.0), "respiration.ie_ratio"),
    (dict(robot_step_length=30.0), "robot.step_length"),           # beyond the 15 mm reach on the default heart
    (dict(robot_step_length=0.0), "robot.step_length"),
    (dict(robot_step_length=2.0, robot_turn_angle=40.0), "robot.turn_angle"),  # a wire would have to retract
    (dict(slip_duration=0.0), "slip.duration"),
    (dict(seed=-1), "seed"),
]


@pytest.mark.parametrize("changes, name", BAD_VALUES,
                         ids=[",".join(f"{k}={v}" for k, v in c.items()) for c, _ in BAD_VALUES])
def test_validate_rejects_bad_values_naming_the_parameter(changes, name):
    params = dataclasses.replace(PlantParameters(), **changes)
    with pytest.raises(ValueError, match=f"'{name}'"):
        params.validate()


def test_step_length_reach_follows_the_heart_size():
    dataclasses.replace(PlantParameters(), robot_step_length=15.0).validate()
    small = dataclasses.replace(PlantParameters(), heart_radius_x=20.0, robot_step_length=12.0)
    with pytest.raises(ValueError, match="'robot.step_length'.*10 mm"):
        small.validate()


def test_joystick_without_an_interval_never_requests_again_after_a_served_step():
    stick = Joystick(0.0, 1.0, 0.0, np.random.default_rng(0))
    stick.served(2.0)  # a step commanded from outside
    for t in np.arange(2.0, 20.0, 0.5):
        stick.update(t)
    assert not stick.pending and stick.requests == 0


def test_joystick_stops_after_its_number_of_requests():
    stick = Joystick(1.0, 0.0, 0.0, np.random.default_rng(0), limit=3)
    for t in np.arange(0.0, 20.0, 0.01):
        stick.update(t)
        if stick.pending:
            stick.served(t)
    assert stick.requests == 3


def test_a_series_of_slips_each_slides_the_foot_by_the_slip_distance():
    robot = make_robot(radius=1000.0, slip=((1.0, 3.0, 5.0), 2.0, 0.25, 180.0))
    start, slipping = robot.location.copy(), []
    for k in range(7000):
        robot.advance(k * 0.001, 0.001)
        slipping.append(robot.slipping)
    assert np.linalg.norm(robot.location - start) == pytest.approx(6.0, abs=0.01)
    assert sum(np.diff(np.array(slipping, dtype=int)) == 1) == 3
