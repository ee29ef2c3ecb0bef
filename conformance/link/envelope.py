"""The motion envelope, enforced in the client: no case can command outside it.

:class:`EnvelopeGuard` sees every call the suite makes (``ArmClient`` asks it
before sending and tells it what came back). For each motion command and each
setting that changes how the arm moves it decides, before anything is sent,
whether the command keeps the arm inside the envelope; a command that would
not raises :class:`EnvelopeRefusal` (the case is ``error``, nothing is sent).

What it knows of the arm, always erring on the safe side:

* **joints**: ``end``, the per-axis interval where the arm stands once every
  queued motion has run (exact after an absolute joint motion; shifted by a
  relative one; widened to everything it may have passed through after a
  ``stop``), and ``reach``, the hull of everywhere it may have been since it
  was last seen at rest. Joint PTP paths lie in the per-axis hull of their
  start and target whatever the arm's interpolation, so a target inside the
  box keeps the path inside it.
* **rest**: the arm is *at rest* when a ``getState`` that started after the
  last motion command had returned reads neither moving (0x02) nor paused
  (0x10) (MID.MOVE.4: the queue is empty and the arm still). Feedback read at
  rest, with no motion command since, re-anchors what the guard knows.
* **Cartesian**: without the arm's kinematics the guard cannot map a pose to
  joints, so a Cartesian target (and every point of a line or arc) must stay
  within :data:`MAX_CARTESIAN_STEP_M` (and its rotation within
  :data:`MAX_CARTESIAN_TURN_RAD`) of the pose last read at rest in the current
  frame, and inside the profile's ``workspace_box`` while the frame is the
  arm's own. PTP Cartesian paths are bounded only by that small step.
* **speed**: motions are refused until a speed ratio at or below the cap has
  been accepted for their kind (joint / Cartesian); a ratio above the cap is
  never sent; a higher maximum speed than the arm reported at the start is
  never sent.

A case marked ``invalid_motion`` (and allowed: the bundled reference, or
``--allow-invalid-motions``) may send motion arguments an arm must refuse
(NaN, inf, a wrong length, a target outside the arm's own soft limits, a ratio
past 100). Should the arm accept one anyway, the guard no longer knows where
it goes and refuses every further motion until the arm is seen at rest again.
A setting an arm must refuse (a NaN home, a negative maximum speed, a singular
base offset) is always sent: the guard blocks what it could lead to instead
(``goHome``, motions at an unknown speed, Cartesian motions in an unknown
frame).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from conformance.link import envelope_geometry as geo
from conformance.link.envelope_geometry import Box, arc_points
from conformance.spec.tolerances import ORTHONORMAL_TOLERANCE
from conformance.spec.vocabulary import (
    CARTESIAN_MOTION_OPERATIONS,
    FLOW_OPERATIONS,
    FRAME_OPERATIONS,
    GRIPPER_OPERATIONS,
    JOINT_MOTION_OPERATIONS,
    MOTION_OPERATIONS,
    RATIO_MAX_PERCENT,
    SPEED_RATIO_SETTERS,
    STATE_MOVING,
    STATE_PAUSED,
)

# A Cartesian target's largest distance (m) and rotation (rad) from the pose
# last read at rest. The cases teach Cartesian targets by joint steps of a few
# hundredths of a radian, which move the tool by centimetres; a tenth of a
# metre leaves room for arcs around such points and nothing more.
MAX_CARTESIAN_STEP_M = 0.15
MAX_CARTESIAN_TURN_RAD = 0.6
# The longest Cartesian path (m) those let through: an arc whose every point
# lies within MAX_CARTESIAN_STEP_M of its start is at most a whole circle of
# that diameter (a line, at most the step itself).
MAX_CARTESIAN_PATH_M = math.pi * MAX_CARTESIAN_STEP_M

# The flow commands that change the current motion (and servoOFF, which ends it).
FLOW_COMMANDS = (*FLOW_OPERATIONS, "servoOFF")
# The operations EnvelopeGuard.before decides on (every other one is let
# through untouched, without taking the lock), and the getters whose replies
# EnvelopeGuard.after learns from.
_DECIDED_OPERATIONS = frozenset(
    (
        *MOTION_OPERATIONS,
        "goHome",
        "resume",
        *GRIPPER_OPERATIONS,
        *FLOW_COMMANDS,
        *SPEED_RATIO_SETTERS,
        "setMaxSpeedJoint",
        "setMaxSpeedCartesian",
        "setHome",
        *FRAME_OPERATIONS,
    )
)
_WATCHED_GETTERS = frozenset(
    ("getState", "getFeedbackPosJoint", "getFeedbackPosCartesian")
)


class EnvelopeRefusal(Exception):
    """A command the guard would not send; the message names case and command."""

    def __init__(self, case_id: str | None, op: str, reason: str) -> None:
        self.case_id = case_id
        self.op = op
        self.reason = reason
        where = f"case {case_id}" if case_id else "the suite"
        super().__init__(
            f"safety envelope: {where} asked for {op}, which was not sent: {reason}"
        )


@dataclass(frozen=True)
class EnvelopeLimits:
    """The bounds the guard enforces (built from the profile and the baseline).

    ``joint_box`` is where the suite may command (the arm's soft limits read
    at the start, narrowed by the profile); ``soft_limits`` the arm's own,
    beyond which a target is an invalid argument the arm must refuse.
    """

    joint_box: tuple[tuple[float, float], ...]
    soft_limits: tuple[tuple[float, float], ...]
    speed_ratio_cap_percent: int
    workspace_box: tuple[tuple[float, float], ...] | None = None
    max_speed_joint: tuple[float, ...] | None = None
    max_speed_cartesian: tuple[float, float] | None = None
    home: tuple[float, ...] | None = None
    base_offset: tuple[tuple[float, ...], ...] | None = None
    cartesian_step_m: float = MAX_CARTESIAN_STEP_M
    cartesian_turn_rad: float = MAX_CARTESIAN_TURN_RAD
    # Where getState does not answer: the arm is at rest once its joint
    # readings keep within ``still_rad`` for ``still_window_s`` (0: never).
    still_window_s: float = 0.0
    still_rad: float = 0.0

    @property
    def axis_num(self) -> int:
        return len(self.joint_box)


def narrowed_box(soft_limits: Sequence[tuple[float, float]], profile_box) -> Box:
    """The soft limits, narrowed by the profile's joint box where it gives one."""
    box = [(float(lo), float(hi)) for lo, hi in soft_limits]
    if profile_box is not None:
        box = [
            (max(lo, float(elo)), min(hi, float(ehi)))
            for (lo, hi), (elo, ehi) in zip(box, profile_box, strict=False)
        ]
    return box


# -- the guard ------------------------------------------------------------------


@dataclass
class _Ticket:
    """What the guard decided before a call, to be settled by its reply."""

    op: str
    invalid: bool = False
    joint_end: Box | None = None  # the joint end if the motion is queued
    cart_end: tuple | None = None  # (centre, radius, rotation or None)
    cart_path: list | None = None  # Cartesian points the motion passes
    ratio_kind: str | None = None
    ratio: int | None = None
    home: list[float] | None = None
    own_frame: bool = False
    rest_before: float | None = None
    drift_m: float | None = None  # a relative Cartesian motion's extent (m)


class EnvelopeGuard:
    """Decides, for each command, whether it stays inside the envelope."""

    def __init__(self, limits: EnvelopeLimits, start_joints: Sequence[float]) -> None:
        self.limits = limits
        self._lock = threading.RLock()
        self.case_id: str | None = None
        self.invalid_allowed = False
        point = [(float(q), float(q)) for q in start_joints[: limits.axis_num]]
        self._end: Box | None = point
        self._reach: Box | None = list(point)
        self._speed: dict[str, int | None] = {"joint": None, "cartesian": None}
        self._home: list[float] | None = (
            list(limits.home) if limits.home is not None else None
        )
        # The pose last read at rest, in the current frame: (position, rotation).
        self._anchor: tuple | None = None
        self._cart_end: tuple | None = None  # (centre, radius, rotation|None)
        self._frame_epoch = 0
        self._motions_in_flight = 0
        self._last_motion_end = time.monotonic()
        self._rest_since: float | None = None  # at rest as of this call start
        # False once getState failed to answer (then rest is read from the
        # joints alone, see _saw_joints_still), True once it answered.
        self._state_answers: bool | None = None
        self._still_from: tuple[float, list[float]] | None = None
        # Cartesian poses read at rest, by (frame epoch, commanded joints): a
        # pose is known again when the arm rests at the same joints.
        self._poses_at: dict[tuple, tuple] = {}
        self._base_own = True
        self._tool_own = True
        # How far (m) relative Cartesian motions may have taken the tool from
        # where the joints were last known inside the box; None: unknown.
        self._drift_m: float | None = 0.0
        # Why the run was halted (no motion is sent from then on), or None:
        # read on every call's path, before :attr:`interrupting`.
        self.halted: str | None = None
        self._cleaning_up = False
        self._halting_thread: int | None = None
        self.refusals: list[EnvelopeRefusal] = []
        self.notes: list[str] = []

    # -- the case the calls belong to --------------------------------------
    def begin_case(self, case_id: str | None, invalid_allowed: bool) -> None:
        with self._lock:
            self.case_id = case_id
            self.invalid_allowed = invalid_allowed

    def halt(self, reason: str) -> None:
        """From now on no motion is sent, and until :meth:`clean_up` every
        call raises KeyboardInterrupt in the caller (the run is over)."""
        with self._lock:
            self.halted = reason
            self._halting_thread = threading.get_ident()

    def clean_up(self) -> None:
        """The run's own way out: stops, settings and getters go again."""
        with self._lock:
            self._cleaning_up = True

    @property
    def interrupting(self) -> str | None:
        """Why calls are refused now (the run was interrupted), or None."""
        if self.halted is None:
            return None
        if self._cleaning_up or threading.get_ident() == self._halting_thread:
            return None  # the run's way out, or the thread sending the stop
        return self.halted

    def resync(self, joints: Sequence[float]) -> None:
        """The arm stands still at ``joints`` with nothing queued."""
        with self._lock:
            point = [(float(q), float(q)) for q in joints[: self.limits.axis_num]]
            self._end = point
            self._reach = list(point)
            self._cart_end = self._anchor_end()

    # -- before a call -------------------------------------------------------
    def before(self, op: str, args: Sequence[Any]) -> _Ticket | None:
        """Raise :class:`EnvelopeRefusal` unless ``op(*args)`` may be sent."""
        if op not in _DECIDED_OPERATIONS:
            return None  # a getter: nothing to decide, no lock on its path
        with self._lock:
            ticket = self._decide(op, list(args))
            # Only a motion ends a rest: a stop, pause or servo off leaves a
            # resting arm at rest.
            if ticket is not None:
                ticket.rest_before = self._rest_since
            if ticket is not None and ticket.op in MOTION_OPERATIONS:
                self._motions_in_flight += 1
                self._rest_since = None
            return ticket

    def _refuse(self, op: str, reason: str):
        refusal = EnvelopeRefusal(self.case_id, op, reason)
        self.refusals.append(refusal)
        raise refusal

    def _decide(self, op: str, args: list) -> _Ticket | None:
        if self.halted is not None and op in MOTION_OPERATIONS + ("resume",):
            self._refuse(op, self.halted)
        if op in JOINT_MOTION_OPERATIONS:
            return self._joint_motion(op, args[0])
        if op in CARTESIAN_MOTION_OPERATIONS:
            return self._cartesian_motion(op, args)
        if op == "goHome":
            return self._go_home()
        if op in GRIPPER_OPERATIONS:
            if op == "moveGripper" and not 0 <= int(args[0]) <= RATIO_MAX_PERCENT:
                return self._invalid(op, f"gripper ratio {args[0]} is past 100 %")
            return _Ticket(op)
        if op == "servoOFF":
            if self._may_be_moving() and not self.invalid_allowed:
                self._refuse(
                    op,
                    "the arm may still be moving, and switching the servo off "
                    "while moving is for cases marked invalid_motion "
                    "(--allow-invalid-motions)",
                )
            return _Ticket(op)
        if op in FLOW_COMMANDS:
            return _Ticket(op)
        if op in SPEED_RATIO_SETTERS:
            return self._speed_ratio(op, int(args[0]))
        if op == "setMaxSpeedJoint":
            return self._max_speed_joint(op, args[0])
        if op == "setMaxSpeedCartesian":
            return self._max_speed_cartesian(op, args[0])
        if op == "setHome":
            return self._set_home(args[0])
        if op in FRAME_OPERATIONS:
            return _Ticket(op, own_frame=self._is_own_frame(op, args[0]))
        return None

    def _is_own_frame(self, op: str, matrix: Any) -> bool:
        """Whether the offset puts the arm's own frame back: the base offset
        read at the start, or (no getter) no control-point offset at all."""
        flat = geo.flat(matrix)
        if flat is None:
            return False
        if op == "setBaseOffset" and self.limits.base_offset is not None:
            own = [float(x) for row in self.limits.base_offset for x in row]
        else:
            own = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0]
        return all(
            abs(a - b) <= ORTHONORMAL_TOLERANCE for a, b in zip(flat, own, strict=True)
        )

    def _invalid(self, op: str, what: str) -> _Ticket:
        if not self.invalid_allowed:
            self._refuse(
                op,
                f"{what}: an invalid motion argument, sent only by cases marked "
                "invalid_motion and only with --allow-invalid-motions (or to the "
                "bundled reference)",
            )
        return _Ticket(op, invalid=True)

    def _outside(self, target: Sequence[float], box: Box) -> list[int]:
        return [
            i
            for i, (q, (lo, hi)) in enumerate(zip(target, box, strict=False))
            if not lo <= q <= hi
        ]

    def _speed_known(self, op: str, kind: str) -> None:
        if self._speed[kind] is None:
            self._refuse(
                op,
                f"no {kind} speed ratio at or below the cap "
                f"({self.limits.speed_ratio_cap_percent} %) has been accepted "
                "by the arm yet",
            )

    def _joint_motion(self, op: str, values: Any) -> _Ticket:
        n = self.limits.axis_num
        try:
            target = [float(v) for v in values]
        except (TypeError, ValueError):
            return self._invalid(op, "the joint values are not numbers")
        if len(target) != n:
            return self._invalid(op, f"{len(target)} joint values for {n} axes")
        if not geo.finite(target):
            return self._invalid(op, "a joint value is NaN or infinite")
        self._speed_known(op, "joint")
        if op == "movePTPJointRel":
            if self._end is None:
                self._refuse(
                    op,
                    "the guard does not know where the previous motion ends "
                    "(read the feedback at rest first)",
                )
            end = [
                (lo + d, hi + d) for (lo, hi), d in zip(self._end, target, strict=True)
            ]
        else:
            end = [(q, q) for q in target]
        corners_lo = [lo for lo, _ in end]
        corners_hi = [hi for _, hi in end]
        beyond = sorted(
            set(self._outside(corners_lo, list(self.limits.soft_limits)))
            | set(self._outside(corners_hi, list(self.limits.soft_limits)))
        )
        if beyond:
            return self._invalid(
                op,
                f"the target is outside the arm's joint soft limits on axes {beyond}",
            )
        outside = sorted(
            set(self._outside(corners_lo, list(self.limits.joint_box)))
            | set(self._outside(corners_hi, list(self.limits.joint_box)))
        )
        if outside:
            self._refuse(
                op,
                f"the target leaves the envelope's joint box on axes {outside} "
                f"(box {self._box_text(self.limits.joint_box)}, target "
                f"{self._box_text(end)})",
            )
        return _Ticket(op, joint_end=end)

    @staticmethod
    def _box_text(box) -> str:
        return "[" + ", ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in box) + "]"

    def _go_home(self) -> _Ticket:
        op = "goHome"
        self._speed_known(op, "joint")
        home = self._home
        if home is None:
            self._refuse(op, "the home position is not known to the guard")
        outside = self._outside(home, list(self.limits.joint_box))
        if outside or len(home) != self.limits.axis_num:
            self._refuse(
                op,
                f"the home {home} is outside the envelope's joint box on axes "
                f"{outside}",
            )
        return _Ticket(op, joint_end=[(q, q) for q in home])

    def _cartesian_motion(self, op: str, args: list) -> _Ticket:
        relative = op.endswith("Rel")
        poses = []
        for value in args:
            flat = geo.flat(getattr(value, "carPos", None))
            if flat is None or not geo.finite(flat) or not geo.finite([value.elbow]):
                return self._invalid(op, "a pose holds NaN, inf or is not 3x4")
            rot = geo.rotation(flat)
            if not geo.orthonormal(rot):
                return self._invalid(op, "a rotation is not orthonormal")
            poses.append((geo.position(flat), rot))
        self._speed_known(op, "cartesian")
        known = self._known_poses()
        if relative and self._cart_end is None:
            return self._drift_motion(op, poses)
        if not known:
            self._refuse(
                op,
                "the guard knows no Cartesian pose of the arm read at rest, at "
                "joints inside the box, in the current frame (read "
                "getFeedbackPosCartesian at rest first); without the arm's "
                "kinematics Cartesian motions keep within "
                f"{self.limits.cartesian_step_m} m of such a pose",
            )
        start = self._cart_end
        circular = op.startswith("moveCircular")
        path: list[tuple[tuple[float, float, float], float]] = []
        if start is None:
            if circular or self._drift_m is None:
                self._refuse(
                    op,
                    "the guard does not know where the previous motion ends "
                    "(read the feedback at rest first)",
                )
            # The start is known in joint space only, inside the box.
            centre, radius, start_rot = None, 0.0, None
        else:
            centre, radius, start_rot = start
            path.append((centre, radius))
        if relative:
            points = [(geo.add(centre, p), radius) for p, _rot in poses]
            rots = [
                None if start_rot is None else geo.matmul(rot, start_rot)
                for _p, rot in poses
            ]
            turn = max(geo.angle_of(rot) for _p, rot in poses)
        else:
            points = [(p, 0.0) for p, _rot in poses]
            rots = [rot for _p, rot in poses]
            turn = 0.0
        if circular:
            slack = max(radius, points[0][1], points[1][1])
            arc = arc_points(centre, points[0][0], points[1][0])
            if arc is None:
                # No circle: an arm must refuse (MID.CIRC.2). With the via point
                # between start and target any reading of it stays on that
                # segment; past them, it is an invalid argument.
                if not geo.between(centre, points[0][0], points[1][0]):
                    return self._invalid(
                        op, "the arc's points are collinear, the via point not between"
                    )
            else:
                samples, sagitta = arc
                path += [(p, slack + sagitta) for p in samples]
        elif centre is not None:
            target, t_slack = points[-1]
            for i in range(1, geo.ARC_CHECK_POINTS):
                f = i / geo.ARC_CHECK_POINTS
                point = geo.add(geo.scale(centre, 1.0 - f), geo.scale(target, f))
                path.append((point, max(radius, t_slack)))
        path += points
        self._check_path(op, path, known)
        for rot in rots:
            angle = (
                turn
                if rot is None
                else min(geo.angle_between(k[1], rot) for k in known)
            )
            if angle > self.limits.cartesian_turn_rad:
                self._refuse(
                    op,
                    f"the target turns {angle:.3f} rad from the poses read at rest "
                    f"(at most {self.limits.cartesian_turn_rad} rad without the "
                    "arm's kinematics)",
                )
        end_point, end_radius = points[-1]
        return _Ticket(op, cart_end=(end_point, end_radius, rots[-1]))

    def _drift_motion(self, op: str, poses: list) -> _Ticket:
        """A relative Cartesian motion from a start known only in joint space
        (inside the joint box): its whole path, and what earlier ones drifted
        since, keeps within the small step of that start."""
        step = self.limits.cartesian_step_m
        if self._drift_m is None:
            self._refuse(
                op,
                "the guard knows neither the Cartesian pose nor the joints where "
                "the previous motion ends (read the feedback at rest first)",
            )
        origin = (0.0, 0.0, 0.0)
        points = [p for p, _rot in poses]
        extent = max(geo.norm(p) for p in points)
        if op.startswith("moveCircular"):
            arc = arc_points(origin, points[0], points[1])
            if arc is None:
                if not geo.between(origin, points[0], points[1]):
                    return self._invalid(
                        op, "the arc's points are collinear, the via point not between"
                    )
            else:
                samples, sagitta = arc
                extent = max(extent, max(geo.norm(p) for p in samples) + sagitta)
        if self._drift_m + extent > step + 1e-12:
            self._refuse(
                op,
                f"the path reaches {self._drift_m + extent:.3f} m from where the "
                f"joints were last known; without the arm's kinematics Cartesian "
                f"motions keep within {step} m of it",
            )
        turn = max(geo.angle_of(rot) for _p, rot in poses)
        if turn > self.limits.cartesian_turn_rad:
            self._refuse(
                op,
                f"the relative rotation turns {turn:.3f} rad (at most "
                f"{self.limits.cartesian_turn_rad} rad without the arm's kinematics)",
            )
        return _Ticket(op, drift_m=extent)

    def _known_poses(self) -> list[tuple]:
        """Poses read at rest at joints inside the box, in the current frame."""
        return [
            pose
            for (epoch, _joints), pose in self._poses_at.items()
            if epoch == self._frame_key()
        ]

    def _check_path(self, op: str, path, known) -> None:
        step = self.limits.cartesian_step_m
        for point, slack in path:
            distance = min(geo.norm(geo.sub(point, k[0])) for k in known) + slack
            if distance > step + 1e-12:
                self._refuse(
                    op,
                    f"the path reaches {distance:.3f} m from the nearest pose read "
                    f"at rest; without the arm's kinematics Cartesian motions "
                    f"keep within {step} m of such poses",
                )
        box = self.limits.workspace_box
        if box is None or not (self._base_own and self._tool_own):
            return
        for point, slack in path:
            for axis, (lo, hi) in zip("xyz", box, strict=True):
                value = point["xyz".index(axis)]
                if value - slack < lo or value + slack > hi:
                    self._refuse(
                        op,
                        f"the path leaves the workspace box on {axis} "
                        f"({value:.4f} m, box [{lo}, {hi}])",
                    )

    def _speed_ratio(self, op: str, ratio: int) -> _Ticket:
        kind = "joint" if op == "setSpeedJoint" else "cartesian"
        cap = self.limits.speed_ratio_cap_percent
        if ratio > RATIO_MAX_PERCENT:
            # A setting the arm must refuse: sent, and should the arm take it,
            # no motion goes until a ratio within the cap is accepted again.
            ticket = _Ticket(op, invalid=True)
        elif ratio > cap:
            self._refuse(op, f"speed ratio {ratio} % is above the cap of {cap} %")
        else:
            ticket = _Ticket(op)
        ticket.ratio_kind, ticket.ratio = kind, ratio
        return ticket

    def _max_speed_joint(self, op: str, values: Any) -> _Ticket:
        known = self.limits.max_speed_joint
        try:
            speeds = [float(v) for v in values]
        except (TypeError, ValueError):
            return _Ticket(op, invalid=True, ratio_kind="joint")
        valid = geo.finite(speeds) and all(v > 0 for v in speeds)
        if valid and known is not None and len(speeds) == len(known):
            faster = [
                i for i, (v, k) in enumerate(zip(speeds, known, strict=True)) if v > k
            ]
            if faster:
                self._refuse(
                    op,
                    f"a maximum joint speed above the arm's own at the start, on "
                    f"axes {faster}",
                )
        return _Ticket(op, invalid=not valid, ratio_kind="joint")

    def _max_speed_cartesian(self, op: str, value: Any) -> _Ticket:
        known = self.limits.max_speed_cartesian
        try:
            speed = (float(value.translation), float(value.rotation))
        except (AttributeError, TypeError, ValueError):
            return _Ticket(op, invalid=True, ratio_kind="cartesian")
        valid = geo.finite(speed) and all(v > 0 for v in speed)
        if valid and known is not None and (speed[0] > known[0] or speed[1] > known[1]):
            self._refuse(
                op, f"a maximum Cartesian speed {speed} above the arm's own {known}"
            )
        return _Ticket(op, invalid=not valid, ratio_kind="cartesian")

    def _set_home(self, values: Any) -> _Ticket:
        try:
            home = [float(v) for v in values]
        except (TypeError, ValueError):
            return _Ticket("setHome", invalid=True)
        valid = len(home) == self.limits.axis_num and geo.finite(home)
        return _Ticket("setHome", invalid=not valid, home=home if valid else None)

    # -- after a call --------------------------------------------------------
    def after(self, ticket: _Ticket | None, op: str, record, outs: tuple = ()) -> None:
        """Settle what the call did: ``record`` is its CallRecord, ``outs`` the
        out-parameters as omniORB gave them."""
        if ticket is None and op not in _WATCHED_GETTERS:
            return
        with self._lock:
            code = record.code
            accepted = code == 0
            # No proper reply (an exception, a timeout): it may have been done.
            unknown = code is None
            if ticket is not None:
                self._settle(ticket, accepted, unknown)
                if ticket.op in MOTION_OPERATIONS:
                    self._motions_in_flight -= 1
                    self._last_motion_end = time.monotonic()
            elif op == "getState":
                self._saw_state(record)
            elif op in ("getFeedbackPosJoint", "getFeedbackPosCartesian") and accepted:
                self._saw_feedback(op, record, outs)

    def _settle(self, t: _Ticket, accepted: bool, unknown: bool) -> None:
        maybe = accepted or unknown
        if t.op in MOTION_OPERATIONS:
            if not maybe:
                # Refused: the arm says it queued nothing, so a rest it was
                # in still holds; the reach counts the target all the same.
                self._rest_since = t.rest_before
                if t.joint_end is not None and self._reach is not None:
                    self._reach = geo.hull(self._reach, t.joint_end)
                return
            if t.invalid:
                self._lose("an invalid motion was not refused")
                return
            if t.drift_m is not None:
                self._end = None
                self._reach = None
                self._cart_end = None
                if self._drift_m is not None:
                    self._drift_m += t.drift_m
                return
            if t.joint_end is not None:
                self._joint_settle(t.joint_end, accepted, unknown)
                self._drift_m = 0.0 if self._end is not None else None
                # The joints move: the pose is known again only at rest.
                self._cart_end = None
                self._anchor = None
            elif t.cart_end is not None:
                # Without the kinematics the joints are not known.
                self._end = None
                self._reach = None
                self._cart_end = t.cart_end if accepted else self._widened(t.cart_end)
                self._drift_m = None
            return
        if t.op in ("stop", "servoOFF") and maybe and t.rest_before is None:
            # The arm comes to rest anywhere along what it might have run.
            self._end = None if self._reach is None else list(self._reach)
            self._cart_end = None
            if self._end is not None:
                self._drift_m = 0.0
            return
        if t.ratio_kind is not None and t.op.startswith("setSpeed"):
            if accepted and not t.invalid:
                self._speed[t.ratio_kind] = t.ratio
            elif maybe:
                self._speed[t.ratio_kind] = None
            return
        if t.ratio_kind is not None and t.invalid and maybe:
            self._speed[t.ratio_kind] = None  # a maximum speed of unknown effect
            return
        if t.op == "setHome" and maybe:
            self._home = t.home if accepted else None
            return
        if t.op in FRAME_OPERATIONS and maybe:
            self._frame_epoch += 1
            self._anchor = None
            self._cart_end = None
            own = accepted and t.own_frame
            if t.op == "setBaseOffset":
                self._base_own = own
            else:
                self._tool_own = own

    def _widened(self, cart_end: tuple) -> tuple:
        centre, radius, _rot = cart_end
        return (centre, radius + self.limits.cartesian_step_m, None)

    def _joint_settle(self, end: Box, accepted: bool, unknown: bool) -> None:
        if accepted:
            self._end = end
        elif unknown and self._end is not None:
            # Queued or not, the guard cannot tell: both ends are possible.
            self._end = geo.hull(self._end, end)
        # An unknown reach (None) stays unknown.
        if self._reach is not None:
            self._reach = geo.hull(self._reach, end)

    def _lose(self, why: str) -> None:
        self._drift_m = None
        self._end = None
        self._reach = None
        self._cart_end = None
        self._anchor = None
        self._speed = {"joint": None, "cartesian": None}
        self.notes.append(f"{self.case_id}: {why}: motions held until the arm rests")

    def _may_be_moving(self) -> bool:
        return self._rest_since is None

    def _saw_state(self, record) -> None:
        if record.code != 0 or not record.outs:
            self._state_answers = False
            return
        try:
            state = int(record.outs[0])
        except (TypeError, ValueError):
            self._state_answers = False
            return
        self._state_answers = True
        if (
            not state & (STATE_MOVING | STATE_PAUSED)
            and self._motions_in_flight == 0
            and record.t_start >= self._last_motion_end
        ):
            self._rested(record.t_start)

    def _saw_joints_still(self, record, joints: list[float]) -> None:
        """Rest from the joints, where getState does not answer: readings
        begun after the last motion's reply that keep within ``still_rad``
        over ``still_window_s`` (the suite's own rest, by the same numbers)."""
        lim = self.limits
        if (
            self._state_answers is not False
            or lim.still_window_s <= 0
            or self._motions_in_flight
            or record.t_start < self._last_motion_end
        ):
            self._still_from = None
            return
        start = self._still_from
        if (
            start is None
            or max(abs(a - b) for a, b in zip(start[1], joints, strict=False))
            > lim.still_rad
        ):
            self._still_from = (record.t_start, joints)
            return
        if record.t_start - start[0] >= lim.still_window_s and (
            self._rest_since is None or self._rest_since < start[0]
        ):
            self._rested(start[0])

    def _rested(self, since: float) -> None:
        """The arm is at rest as of ``since`` (a call's start)."""
        self._rest_since = since
        if self._end is not None and all(lo == hi for lo, hi in self._end):
            self._reach = list(self._end)
            if self._anchor is None:
                # (Every getState at rest comes here: no key to build when
                # no pose was ever read at rest.)
                if self._poses_at:
                    self._anchor = self._poses_at.get(self._pose_key())
                self._cart_end = self._anchor_end()

    def _pose_key(self) -> tuple | None:
        if self._end is None or not all(lo == hi for lo, hi in self._end):
            return None
        return (self._frame_key(), tuple(round(lo, 6) for lo, _ in self._end))

    def _frame_key(self) -> object:
        """The arm's own frame is one frame however often it is put back."""
        return "own" if self._base_own and self._tool_own else self._frame_epoch

    def _at_rest_for(self, record) -> bool:
        return (
            self._rest_since is not None
            and self._motions_in_flight == 0
            and record.t_start >= self._rest_since
            and record.t_start >= self._last_motion_end
        )

    def _saw_feedback(self, op: str, record, outs: tuple) -> None:
        value = outs[0] if outs else None
        if op == "getFeedbackPosJoint" and self._state_answers is False:
            try:
                still = [float(v) for v in value][: self.limits.axis_num]
            except (TypeError, ValueError):
                still = []
            if still and geo.finite(still):
                self._saw_joints_still(record, still)
        if not self._at_rest_for(record):
            return
        if op == "getFeedbackPosJoint":
            try:
                joints = [float(v) for v in value][: self.limits.axis_num]
            except (TypeError, ValueError):
                return
            if len(joints) == self.limits.axis_num and geo.finite(joints):
                point = [(q, q) for q in joints]
                self._end = point
                self._reach = list(point)
                inside = not self._outside(joints, list(self.limits.joint_box))
                self._drift_m = 0.0 if inside else None
            return
        flat = geo.flat(getattr(value, "carPos", None))
        if flat is None or not geo.finite(flat):
            return
        rot = geo.rotation(flat)
        if geo.orthonormal(rot):
            self._anchor = (geo.position(flat), rot)
            self._cart_end = self._anchor_end()
            key = self._pose_key()
            if key is not None and self._drift_m == 0.0:
                self._poses_at[key] = self._anchor

    def _anchor_end(self) -> tuple | None:
        if self._anchor is None:
            return None
        return (self._anchor[0], 0.0, self._anchor[1])

    # -- what the guard is ---------------------------------------------------
    def describe(self) -> list[str]:
        """The envelope, line by line (for --dry-run and the report)."""
        lim = self.limits
        return describe_limits(lim)


def describe_limits(lim: EnvelopeLimits) -> list[str]:
    lines = [
        f"joint box (rad or m, per axis): {EnvelopeGuard._box_text(lim.joint_box)}",
        f"speed ratio cap: {lim.speed_ratio_cap_percent} %",
    ]
    if lim.workspace_box is not None:
        lines.append(
            f"workspace box (m, x y z): {EnvelopeGuard._box_text(lim.workspace_box)}"
        )
    else:
        lines.append("workspace box: none given (no Cartesian bound is known)")
    lines.append(
        f"Cartesian motions: within {lim.cartesian_step_m} m and "
        f"{lim.cartesian_turn_rad} rad of the pose last read at rest (PTP "
        "Cartesian paths are not bounded by the arm's kinematics)"
    )
    return lines
