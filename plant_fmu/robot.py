"""HeartLander's inchworm gait: two suction feet and two drive wires.

A step, started by a rising edge of the step command while the robot is idle, runs
through these gait phases (`GaitPhase`):

  RELEASE_FRONT  front suction off; the vacuum vents for `release_time`.
  EXTEND         wires extend the front foot for `step_duration` (the step onset is its start).
  ATTACH_FRONT   front suction on, attached after `attach_time`.
  RELEASE_BACK   back suction off, released after `attach_time`.
  RETRACT        wires retract, pulling the back foot after the front for `retract_duration`.
  ATTACH_BACK    back suction on, attached after `attach_time`; then the step is done.

The tracker coil sits on the front foot, so only EXTEND (and a slip) moves the tracked
location E. Unequal left/right wire extension yaws the front foot by
(d_R - d_L) / wire_spacing. `suction.front`/`suction.back` are true while the foot is
attached: false from the start of its release until its attachment is complete.
"""
from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from fmu_common.state import Field, StateError

from .surface import Ellipsoid, rotate_about, tangent_heading

_EPS = 1e-9
ON_SURFACE = 1e-9  # relative: how far a loaded location may be off the surface, a heading off unit and tangent


class GaitPhase(IntEnum):
    IDLE = 0
    RELEASE_FRONT = 1
    EXTEND = 2
    ATTACH_FRONT = 3
    RELEASE_BACK = 4
    RETRACT = 5
    ATTACH_BACK = 6


# The phases by foot, and the ones tested every step, as module constants: an enum member
# looked up on its class costs several times a global (the properties run every step).
_IDLE, _EXTEND, _RETRACT = GaitPhase.IDLE, GaitPhase.EXTEND, GaitPhase.RETRACT
_FRONT_ATTACHED = (GaitPhase.IDLE, GaitPhase.RELEASE_BACK, GaitPhase.RETRACT, GaitPhase.ATTACH_BACK)
_BACK_ATTACHED = (GaitPhase.IDLE, GaitPhase.RELEASE_FRONT, GaitPhase.EXTEND, GaitPhase.ATTACH_FRONT)


class Robot:
    """Front-foot location and heading on the surface, the gait and scripted slips.

    `slip` is (start times, distance, duration, direction): each slip slides the front foot
    `distance` over `duration` in `direction` (degrees from the heading), with no wire motion.

    Parameters
    ----------
    surface : Ellipsoid
        The heart's surface.
    location : numpy.ndarray
        The front foot's start, on the surface [mm].
    heading : numpy.ndarray
        The start direction, projected onto the tangent plane.
    step_length : float
        Wire extension of a straight step [mm].
    turn_angle : float
        Heading change per step [rad]; the wires differ by `wire_spacing * turn_angle`.
    wire_spacing : float
        Distance between the two drive wires [mm].
    durations : dict of GaitPhase to float
        Each gait phase's duration [s].
    slip : tuple
        (start times [s], distance [mm], duration [s], direction [deg]).
    """

    def __init__(self, surface: Ellipsoid, location: np.ndarray, heading: np.ndarray,
                 step_length: float, turn_angle: float, wire_spacing: float,
                 durations: dict[GaitPhase, float], slip: tuple[tuple[float, ...], float, float, float]) -> None:
        self.surface = surface
        self.location = location
        self.normal = surface.normal(location)
        self.heading = tangent_heading(self.normal, heading)
        half = 0.5 * wire_spacing * turn_angle
        self.extension = (step_length - half, step_length + half)  # left, right wires
        self.wire_spacing = wire_spacing
        self.durations = durations
        self.slip_times, self.slip_distance, self.slip_duration, self.slip_direction = slip
        self.phase = GaitPhase.IDLE
        self.phase_left = 0.0
        self.step_count = 0
        self.onsets = 0  # steps whose extension has begun
        self.slipping = False
        self.moves = 0  # counts changes of location or heading

    @property
    def idle(self) -> bool:
        return self.phase == _IDLE

    @property
    def front_attached(self) -> bool:
        return self.phase in _FRONT_ATTACHED

    @property
    def back_attached(self) -> bool:
        return self.phase in _BACK_ATTACHED

    # --- state (fmu_common.state): the front foot's place and the gait; the normal follows the place,
    # `slipping` is set by every advance
    def state_fields(self) -> tuple[Field, ...]:
        return (Field("location", "array", (3,)), Field("heading", "array", (3,)),
                Field("phase", "int", choices=tuple(int(p) for p in GaitPhase)),
                Field("phase_left", "float", low=-1.0, high=max(self.durations.values(), default=0.0)),
                Field("step_count", "int", low=0, high=2**31 - 1),  # an output: an FMI Integer
                Field("onsets", "int", low=0, high=2**62),
                Field("moves", "int", low=0, high=2**62))

    def state(self) -> dict:
        return {"location": self.location.copy(), "heading": self.heading.copy(), "phase": int(self.phase),
                "phase_left": self.phase_left, "step_count": self.step_count, "onsets": self.onsets,
                "moves": self.moves}

    def load_state(self, values: dict) -> None:
        """(A negative phase_left, as rounding leaves one, ends its phase at the next advance.)"""
        location, heading = values["location"].copy(), values["heading"].copy()
        u = self.surface.normalized(location)
        if abs(math.sqrt(u @ u) - 1.0) > ON_SURFACE:
            raise StateError(f"field 'robot.location': {location.tolist()} is not on the heart's surface")
        normal = self.surface.normal(location)
        if abs(math.sqrt(heading @ heading) - 1.0) > ON_SURFACE or abs(heading @ normal) > ON_SURFACE:
            raise StateError("field 'robot.heading': not a unit vector tangent to the surface at the location")
        self.location, self.normal, self.heading = location, normal, heading
        self.phase, self.phase_left = GaitPhase(values["phase"]), values["phase_left"]
        self.step_count, self.onsets, self.moves = values["step_count"], values["onsets"], values["moves"]

    def wire_velocities(self) -> tuple[float, float]:
        """Drive-wire velocities (vL, vR) [mm/s] of the current gait phase."""
        if self.phase == _EXTEND:
            t = self.durations[_EXTEND]
            return self.extension[0] / t, self.extension[1] / t
        if self.phase == _RETRACT:
            t = self.durations[_RETRACT]
            return -self.extension[0] / t, -self.extension[1] / t
        return 0.0, 0.0

    def command(self) -> bool:
        """Start a step if none is under way; returns whether one started."""
        if not self.idle:
            return False
        self._enter(GaitPhase.RELEASE_FRONT)
        return True

    def advance(self, t: float, dt: float) -> None:
        """Move the gait and the front foot from t to t + dt, splitting at phase changes."""
        end = t + dt
        while t < end - _EPS:
            segment = end - t
            idle = self.idle  # no segment changes the phase before its end
            if not idle:
                segment = min(segment, self.phase_left)
            if self.slip_times:
                segment = self._slip_segment(t, segment)
            if self.phase == _EXTEND or (self.slip_times and self._slip_at(t)):
                self._move(t, segment)  # else the front foot holds: nothing moves (the common case, kept cheap)
            t += segment
            if not idle:
                self.phase_left -= segment
                if self.phase_left <= _EPS:
                    self._next_phase()
        self.slipping = bool(self.slip_times) and self._slip_at(t + _EPS)

    def _slip_at(self, t: float) -> bool:
        """Whether a slip is under way at time t."""
        for start in self.slip_times:  # a loop, not any(): this runs every step
            if start - _EPS <= t < start + self.slip_duration - _EPS:
                return True
        return False

    def _slip_segment(self, t: float, segment: float) -> float:
        """Shorten a segment so that it does not straddle a slip's start or end."""
        for start in self.slip_times:
            for edge in (start, start + self.slip_duration):
                if t < edge - _EPS < t + segment:
                    segment = edge - t
        return segment

    def _move(self, t: float, segment: float) -> None:
        """Move the front foot over a segment in which it extends or slips."""
        extending = self.phase == _EXTEND
        forward = 0.0
        yaw = 0.0
        if extending:
            v_left, v_right = self.wire_velocities()
            forward = 0.5 * (v_left + v_right) * segment
            yaw = (v_right - v_left) / self.wire_spacing * segment
        displacement = forward * self.heading
        if self._slip_at(t):
            direction = rotate_about(self.heading, self.normal, math.radians(self.slip_direction))
            displacement = displacement + direction * (self.slip_distance * segment / self.slip_duration)
        if forward == 0.0 and yaw == 0.0 and not displacement.any():
            return
        self.moves += 1
        self.location = self.surface.project(self.location + displacement)
        self.normal = self.surface.normal(self.location)
        self.heading = tangent_heading(self.normal, rotate_about(self.heading, self.normal, yaw))

    def _enter(self, phase: GaitPhase) -> None:
        self.phase = phase
        self.phase_left = self.durations.get(phase, 0.0)
        if phase == GaitPhase.EXTEND:
            self.onsets += 1

    def _next_phase(self) -> None:
        if self.phase == GaitPhase.ATTACH_BACK:
            self.phase = GaitPhase.IDLE
            self.step_count += 1
            return
        self._enter(GaitPhase(self.phase + 1))
        if self.phase_left <= _EPS:  # zero-length phases pass at once
            self._next_phase()
