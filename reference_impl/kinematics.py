"""Forward and inverse kinematics of the reference arm models (Pinocchio).

Poses are 4x4 homogeneous transforms of the ``flange`` link in the
``base_link`` frame; joint vectors hold the arm axes only (the gripper joint
is locked out of the kinematic model).

What a Cartesian target controls depends on the model's ``task`` (rules
MID.AXES.1-7): ``x``, ``xy``, ``xyz`` (position components), ``scara``
(position and yaw = atan2(R[1,0], R[0,0])), ``position_approach`` (position
and the tool Z axis, R[:, 2]), ``full`` (the whole pose) and ``full_elbow``
(the whole pose and the swivel angle).

IK is closed form wherever the geometry allows (six_axis, seven_axis, scara4,
five_axis; the lengths are read from the URDF and its shape is checked), each
result refined by a few Newton steps; the gantries (and any model without a
closed form) use damped least squares inside the joint limits, from the seed
and then from fixed restart points. Of several solutions, the one nearest the
seed wins; rotary values are moved by whole turns into the limits.

structFlag bits (``CarPosWithElbow.structFlag``)
------------------------------------------------
Only six_axis and seven_axis have posture branches; every other model reports
0 and ignores a requested flag. A set bit is the posture named below.

six_axis (closed form; the wrist centre W is where axes 4, 5 and 6 meet):

- ``0x1`` SHOULDER_BACK: W lies behind joint 1's axis, seen along the link-1
  X axis (J1 turned by pi from facing W).
- ``0x2`` ELBOW_DOWN: the elbow lies below the shoulder-wrist line, seen in
  the arm plane with W ahead (in the front posture: the forearm folded under).
- ``0x4`` WRIST_FLIP: sin(J5) < 0.

seven_axis (closed form of the S-R-S arm; S is the shoulder point where axes
1-3 meet, E the elbow, W the wrist point where axes 5-7 meet). The eight
branches reach the same pose with the same swivel angle:

- ``0x1`` SHOULDER_BACK: sin(J2) < 0.
- ``0x2`` ELBOW_DOWN: J4 < 0.
- ``0x4`` WRIST_FLIP: sin(J6) < 0.

On a branch boundary (a singularity) the bit cannot be told apart; the one
boundary solution then stands for both values of that bit.

Swivel angle (``CarPosWithElbow.elbow``, seven_axis, rule MID.AXES.7)
--------------------------------------------------------------------
The angle, in rad, of the elbow E about the shoulder-wrist line, turning by
the right-hand rule about the direction from S to W. It is 0 when E lies in
the reference plane, the plane through S-W that contains the base Z axis, on
the +Z side of the line ("elbow up"). When S-W is within
``SWIVEL_VERTICAL_TOLERANCE`` of vertical the base X axis replaces Z. A
straight arm (E on the line) has swivel 0.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterator, Sequence

import numpy as np
import pinocchio as pin

from reference_impl.models import FLANGE_LINK, GRIPPER_JOINT, ArmModel

SHOULDER_BACK = 0x1
ELBOW_DOWN = 0x2
WRIST_FLIP = 0x4
STRUCT_FLAG_MASK = SHOULDER_BACK | ELBOW_DOWN | WRIST_FLIP
BRANCH_MODELS = ("full", "full_elbow")  # the tasks whose models have branches

# An IK result must match the target this closely on the controlled components.
IK_POSITION_TOLERANCE_M = 1e-9
IK_ROTATION_TOLERANCE_RAD = 1e-9
# Iterations stop once the residual is this small (well below the tolerance).
_CONVERGED = 1e-12
# Levenberg-Marquardt bias (Sugihara 2011): keeps steps bounded at
# singularities, small enough not to slow the final convergence.
_DAMPING_BIAS = 1e-6
_DLS_MAX_ITERATIONS = 80
_REFINE_MAX_ITERATIONS = 5
# Extra deterministic starting points tried when the seed does not converge.
_DLS_RESTARTS = 12
# Below this, a sine/length counts as zero (a singular configuration).
_SINGULAR = 1e-9
SWIVEL_VERTICAL_TOLERANCE = 1e-6
# When the seed's swivel angle is out of the limits (and none was asked for),
# the swivel angles tried instead, in steps of this size.
SWIVEL_SCAN_STEP_RAD = math.radians(5.0)
_STRAIGHT = 1e-12  # 1 - |cos| of a link pair below which it counts as straight
_TWO_PI = 2.0 * math.pi


class Kinematics:
    """FK, Jacobian and IK of one arm model (thread-safe: data per thread)."""

    def __init__(self, model: ArmModel) -> None:
        self.model = model
        self.n = model.axis_num
        full = pin.buildModelFromUrdf(str(model.urdf_path))
        if full.existJointName(GRIPPER_JOINT):
            locked = [full.getJointId(GRIPPER_JOINT)]
            full = pin.buildReducedModel(full, locked, pin.neutral(full))
        names = tuple(full.names[i] for i in range(1, full.njoints))
        if names != model.joint_names or full.nq != self.n or full.nv != self.n:
            raise ValueError(
                f"{model.urdf_path}: kinematic joints {names} do not match "
                f"the arm axes {model.joint_names}"
            )
        if not full.existFrame(FLANGE_LINK):
            raise ValueError(f"{model.urdf_path}: no link {FLANGE_LINK!r}")
        self._pm = full
        self._fid = full.getFrameId(FLANGE_LINK)
        self._lower = np.array(model.lower, dtype=float)
        self._upper = np.array(model.upper, dtype=float)
        self._revolute = np.array([k == "revolute" for k in model.joint_kinds])
        self._local = threading.local()
        self._task = model.task
        self._closed = (
            _CLOSED_FORMS[model.task](self) if model.task in _CLOSED_FORMS else None
        )
        rng = np.random.default_rng(0)  # fixed: restarts must be deterministic
        mid = 0.5 * (self._lower + self._upper)
        starts = [np.array(model.home, dtype=float), mid]
        span = self._upper - self._lower
        starts += [
            self._lower + span * (0.1 + 0.8 * rng.random(self.n))
            for _ in range(_DLS_RESTARTS)
        ]
        self._starts = tuple(starts)

    # ----------------------------------------------------------------- basics
    def _data(self) -> pin.Data:
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self._pm.createData()
        return data

    def _q(self, q: Sequence[float] | np.ndarray, what: str = "q") -> np.ndarray:
        arr = np.asarray(q, dtype=float).reshape(-1)
        if arr.shape != (self.n,):
            raise ValueError(f"{what} needs {self.n} joint values, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{what} must be finite, got {arr.tolist()}")
        return arr

    def fk(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """4x4 pose of the flange in the base frame."""
        data = self._data()
        pin.framesForwardKinematics(self._pm, data, self._q(q))
        return data.oMf[self._fid].homogeneous.copy()

    def fk_many(self, qs: np.ndarray) -> list[np.ndarray]:
        """:meth:`fk` of each row of ``qs`` (finite joint values, checked by
        the caller): the same poses, without a check per pose."""
        data = self._data()
        pm, fid, oMf = self._pm, self._fid, data.oMf
        poses = []
        for q in np.ascontiguousarray(qs, dtype=float):
            pin.framesForwardKinematics(pm, data, q)
            poses.append(oMf[fid].homogeneous.copy())
        return poses

    def jacobian(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """6 x n Jacobian (linear; angular) at the flange, LOCAL_WORLD_ALIGNED."""
        data = self._data()
        jac = pin.computeFrameJacobian(
            self._pm, data, self._q(q), self._fid, pin.LOCAL_WORLD_ALIGNED
        )
        return np.array(jac, dtype=float).reshape(6, self.n)  # n = 1 comes flat

    def joint_origins(self, q: Sequence[float] | np.ndarray) -> np.ndarray:
        """n x 3 positions of the joint frames J1..Jn in the base frame."""
        data = self._data()
        pin.forwardKinematics(self._pm, data, self._q(q))
        return np.array([data.oMi[i].translation for i in range(1, self.n + 1)])

    def within_limits(self, q: Sequence[float] | np.ndarray) -> bool:
        arr = self._q(q)
        return bool(np.all(arr >= self._lower) and np.all(arr <= self._upper))

    # ---------------------------------------------------------------- posture
    def struct_flag(self, q: Sequence[float] | np.ndarray) -> int:
        """Posture bits of q (see the module docstring); 0 without branches."""
        if not isinstance(self._closed, (_SixAxis, _SevenAxis)):
            return 0
        return self._closed.flag_of(self._q(q))

    def elbow(self, q: Sequence[float] | np.ndarray) -> float:
        """Swivel angle of q (seven_axis), 0.0 for every other model."""
        if not isinstance(self._closed, _SevenAxis):
            return 0.0
        return self._closed.swivel_of(self._q(q))

    # ----------------------------------------------------------------- errors
    def task_error(self, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
        """(position m, rotation rad) between two poses, controlled parts only."""
        a, b = _pose(a), _pose(b)
        dp = b[:3, 3] - a[:3, 3]
        task = self._task
        if task == "x":
            return abs(float(dp[0])), 0.0
        if task == "xy":
            return float(np.hypot(dp[0], dp[1])), 0.0
        pos = float(np.linalg.norm(dp))
        if task == "xyz":
            return pos, 0.0
        if task == "scara":
            return pos, abs(_wrap(_yaw(b) - _yaw(a)))
        if task == "position_approach":
            return pos, _angle_between(a[:3, 2], b[:3, 2])
        return pos, float(np.linalg.norm(pin.log3(b[:3, :3] @ a[:3, :3].T)))

    def _residual(
        self, target: np.ndarray, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Task residual (target - current) and its Jacobian at q."""
        data = self._data()
        jac = pin.computeFrameJacobian(
            self._pm, data, q, self._fid, pin.LOCAL_WORLD_ALIGNED
        ).reshape(6, self.n)
        cur = data.oMf[self._fid]
        p, rot = cur.translation, cur.rotation
        dp = target[:3, 3] - p
        task = self._task
        if task == "x":
            return dp[:1], jac[:1]
        if task == "xy":
            return dp[:2], jac[:2]
        if task == "xyz":
            return dp, jac[:3]
        if task == "scara":
            yaw_err = _wrap(_yaw(target) - math.atan2(rot[1, 0], rot[0, 0]))
            return np.append(dp, yaw_err), np.vstack([jac[:3], jac[5:6]])
        if task == "position_approach":
            w = _rotation_taking(rot[:, 2], target[:3, 2])
            basis = rot[:, :2].T  # the two directions that tilt the tool Z axis
            return (
                np.concatenate([dp, basis @ w]),
                np.vstack([jac[:3], basis @ jac[3:]]),
            )
        dr = pin.log3(target[:3, :3] @ rot.T)
        return np.concatenate([dp, dr]), jac

    def _accurate(self, target: np.ndarray, q: np.ndarray) -> bool:
        pos, rot = self.task_error(target, self.fk(q))
        return pos <= IK_POSITION_TOLERANCE_M and rot <= IK_ROTATION_TOLERANCE_RAD

    # --------------------------------------------------------------------- IK
    def ik(
        self,
        target: np.ndarray,
        q_seed: Sequence[float] | np.ndarray,
        struct_flag: int | None = None,
        elbow: float | None = None,
    ) -> np.ndarray | None:
        """Joint values inside the hard limits that reach ``target``, or None.

        Only the components the model's task controls are matched. Without
        ``struct_flag`` the solution nearest ``q_seed`` is chosen; with it
        (six_axis, seven_axis) only that branch. ``elbow`` is the swivel
        angle for seven_axis (None: the seed's, or the nearest one the limits
        allow) and ignored otherwise. A malformed target, seed or elbow
        (wrong shape, not finite) raises ValueError.
        """
        target = _pose(target)
        # A rotation part that is orthonormal only to the spec's 1e-6 (rounded
        # digits) cannot be matched to 1e-9: solve for the nearest rotation.
        target[:3, :3] = _nearest_rotation(target[:3, :3])
        seed = np.clip(self._q(q_seed, "q_seed"), self._lower, self._upper)
        if struct_flag is not None:
            struct_flag = int(struct_flag) & STRUCT_FLAG_MASK
        if elbow is not None and not math.isfinite(elbow):
            raise ValueError(f"elbow must be finite, got {elbow}")
        closed = self._closed
        if closed is None:
            return self._ik_numeric(target, seed)
        if isinstance(closed, _SixAxis):
            return self._nearest(
                target, seed, closed.candidates(target, seed, struct_flag)
            )
        if not isinstance(closed, _SevenAxis):
            return self._nearest(target, seed, closed.candidates(target, seed))
        if elbow is not None:
            raw = closed.candidates(target, seed, struct_flag, float(elbow))
            return self._nearest(target, seed, raw)
        # Any swivel angle will do: the seed's if the limits allow it, else
        # the nearest one that they do.
        for swivel in _swivel_scan(closed.swivel_of(seed)):
            raw = closed.candidates(target, seed, struct_flag, swivel)
            best = self._nearest(target, seed, raw)
            if best is not None:
                return best
        return None

    def _nearest(
        self, target: np.ndarray, seed: np.ndarray, raw: Iterator[np.ndarray]
    ) -> np.ndarray | None:
        """Of the closed-form candidates, the valid one nearest the seed."""
        best: np.ndarray | None = None
        best_dist = math.inf
        for q in raw:
            q = self._wrap_near(q, seed)
            if q is None:
                continue
            q = self._refine(target, q)
            if q is None:
                continue
            dist = float(np.linalg.norm(q - seed))
            if dist < best_dist:  # strict: the first of equals wins
                best, best_dist = q, dist
        return best

    def _ik_numeric(self, target: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        for start in (seed, *self._starts):
            q = self._dls(target, start, _DLS_MAX_ITERATIONS, _DAMPING_BIAS)
            if q is not None:
                return q
        return None

    def _refine(self, target: np.ndarray, q: np.ndarray) -> np.ndarray | None:
        """A few Newton steps on an (already close) closed-form result."""
        return self._dls(target, q, _REFINE_MAX_ITERATIONS, _SINGULAR)

    def _dls(
        self, target: np.ndarray, q0: np.ndarray, iterations: int, bias: float
    ) -> np.ndarray | None:
        """Damped least squares inside the limits; the result or None."""
        q = q0.copy()
        for _ in range(iterations):
            r, jac = self._residual(target, q)
            err = float(r @ r)
            if err < _CONVERGED**2:
                break
            hess = jac.T @ jac + (0.5 * err + bias) * np.eye(self.n)
            q_next = np.clip(
                q + np.linalg.solve(hess, jac.T @ r), self._lower, self._upper
            )
            if np.max(np.abs(q_next - q)) < _CONVERGED**2:
                break  # stalled (at a limit or a local minimum)
            q = q_next
        return q if self._accurate(target, q) else None

    def _wrap_near(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray | None:
        """Rotary values moved by whole turns into the limits, nearest the seed."""
        out = q.copy()
        for i in np.flatnonzero(self._revolute):
            lo, up = self._lower[i], self._upper[i]
            k_min = math.ceil((lo - q[i]) / _TWO_PI - 1e-12)
            k_max = math.floor((up - q[i]) / _TWO_PI + 1e-12)
            if k_min > k_max:
                return None
            k_best = round((seed[i] - q[i]) / _TWO_PI)
            k = min(max(k_best, k_min), k_max)
            out[i] = min(max(q[i] + k * _TWO_PI, lo), up)
        if np.any(out < self._lower) or np.any(out > self._upper):
            return None  # a linear axis out of range
        return out


# ---------------------------------------------------------------- closed forms
class _SixAxis:
    """Closed form of six_axis: 6R, axes Z Y Y X Y X, spherical wrist.

    The geometry is read from the URDF (through Pinocchio) and checked, so
    the URDF stays the one home of every length.
    """

    _AXES = ("RZ", "RY", "RY", "RX", "RY", "RX")

    def __init__(self, kin: Kinematics) -> None:
        pm = kin._pm
        _check_structure(pm, self._AXES)
        data = pm.createData()
        pin.framesForwardKinematics(pm, data, np.zeros(pm.nq))
        o = [data.oMi[i].translation.copy() for i in range(pm.njoints)]
        shoulder, elbow, wrist = o[2], o[3], o[5]
        ok = (
            _near0(o[1][:2])
            and _near0(shoulder[1])
            and _near0(elbow[:2] - shoulder[:2])
            and _near0(wrist[1])
            and _near0(o[4][1:] - wrist[1:])
            and _near0(o[6] - wrist)
        )
        if not ok:
            raise ValueError("six_axis URDF does not have the expected geometry")
        self.kin = kin
        self.a1, self.d1 = float(shoulder[0]), float(shoulder[2])
        self.a2 = float(elbow[2] - shoulder[2])
        fore = wrist - elbow
        self.len_fore = float(math.hypot(fore[0], fore[2]))
        self.phi = math.atan2(fore[2], fore[0])  # elbow offset angle
        flange = data.oMf[kin._fid]
        self.wrist_in_flange = flange.rotation.T @ (wrist - flange.translation)
        self.tool_rot = flange.rotation.copy()  # flange rotation at q = 0

    def flag_of(self, q: np.ndarray) -> int:
        wrist = self.kin.joint_origins(q)[4]
        back = wrist[0] * math.cos(q[0]) + wrist[1] * math.sin(q[0]) < 0.0
        folded = math.cos(q[2] - self.phi) < 0.0  # sin(beta) > 0
        flag = SHOULDER_BACK if back else 0
        if folded != back:
            flag |= ELBOW_DOWN
        if math.sin(q[4]) < 0.0:
            flag |= WRIST_FLIP
        return flag

    def candidates(
        self, target: np.ndarray, seed: np.ndarray, flag: int | None
    ) -> Iterator[np.ndarray]:
        rot, p = target[:3, :3], target[:3, 3]
        w = p + rot @ self.wrist_in_flange
        radial = math.hypot(w[0], w[1])
        a2, lf = self.a2, self.len_fore
        for back in (False, True):
            if flag is not None and bool(flag & SHOULDER_BACK) != back:
                continue
            if radial < _SINGULAR:
                q1 = seed[0]  # wrist on axis 1: any J1 does; keep the seed's
            else:
                q1 = math.atan2(w[1], w[0])
            if back:
                q1 += math.pi
            x = (-radial if back else radial) - self.a1
            z = w[2] - self.d1
            cos_beta = (x * x + z * z - a2 * a2 - lf * lf) / (2.0 * a2 * lf)
            if abs(cos_beta) > 1.0 + 1e-12:
                continue  # out of reach
            beta_abs = _acos(cos_beta)
            for down in (False, True):
                if flag is not None and bool(flag & ELBOW_DOWN) != down:
                    continue
                beta = beta_abs if down != back else -beta_abs
                upper_arm = math.atan2(z, x) - math.atan2(
                    lf * math.sin(beta), a2 + lf * math.cos(beta)
                )
                q2 = 0.5 * math.pi - upper_arm
                q3 = -(upper_arm + beta) + self.phi - q2
                r03 = _rz(q1) @ _ry(q2 + q3)
                m = r03.T @ rot @ self.tool_rot.T
                for flip in (False, True):
                    if flag is not None and bool(flag & WRIST_FLIP) != flip:
                        continue
                    q4, q5, q6 = _euler_xyx(m, flip, seed[3])
                    yield np.array([q1, q2, q3, q4, q5, q6])


class _SevenAxis:
    """Closed form of seven_axis: S-R-S, axes Z Y Z Y Z Y Z, with swivel."""

    _AXES = ("RZ", "RY", "RZ", "RY", "RZ", "RY", "RZ")

    def __init__(self, kin: Kinematics) -> None:
        pm = kin._pm
        _check_structure(pm, self._AXES)
        data = pm.createData()
        pin.framesForwardKinematics(pm, data, np.zeros(pm.nq))
        origins = [data.oMi[i].translation.copy() for i in range(1, pm.njoints)]
        if not all(_near0(o[:2]) for o in origins):
            raise ValueError("seven_axis URDF does not have the expected geometry")
        self.kin = kin
        self.shoulder = origins[1]
        elbow, wrist = origins[3], origins[5]
        self.d_se = float(np.linalg.norm(elbow - self.shoulder))
        self.d_ew = float(np.linalg.norm(wrist - elbow))
        flange = data.oMf[kin._fid]
        self.wrist_in_flange = flange.rotation.T @ (wrist - flange.translation)
        self.tool_rot = flange.rotation.copy()

    def flag_of(self, q: np.ndarray) -> int:
        flag = SHOULDER_BACK if math.sin(q[1]) < 0.0 else 0
        if q[3] < 0.0:
            flag |= ELBOW_DOWN
        if math.sin(q[5]) < 0.0:
            flag |= WRIST_FLIP
        return flag

    def swivel_of(self, q: np.ndarray) -> float:
        o = self.kin.joint_origins(q)
        sw = o[5] - self.shoulder
        dist = float(np.linalg.norm(sw))
        if dist < _SINGULAR:
            return 0.0
        u = sw / dist
        e = o[3] - self.shoulder
        e = e - (e @ u) * u
        if np.linalg.norm(e) < _SINGULAR:
            return 0.0  # straight arm: the elbow is on the line
        ref = _swivel_reference(u)
        return math.atan2(float(u @ np.cross(ref, e)), float(ref @ e))

    def _straight_arm_bend(
        self, z3: np.ndarray, seed: np.ndarray, u: np.ndarray, ref: np.ndarray
    ) -> np.ndarray:
        """J4's axis for a straight arm, where any axis across it will do:
        the seed's, so that the nearest solution is the seed's posture."""
        data = self.kin._data()
        pin.forwardKinematics(self.kin._pm, data, seed)
        y = data.oMi[4].rotation[:, 1] * (1.0 if seed[3] >= 0.0 else -1.0)
        y = y - (y @ z3) * z3
        if np.linalg.norm(y) < _SINGULAR:
            return np.cross(u, ref)
        return y

    def candidates(
        self, target: np.ndarray, seed: np.ndarray, flag: int | None, swivel: float
    ) -> Iterator[np.ndarray]:
        rot, p = target[:3, :3], target[:3, 3]
        w = p + rot @ self.wrist_in_flange
        sw = w - self.shoulder
        dist = float(np.linalg.norm(sw))
        d_se, d_ew = self.d_se, self.d_ew
        if dist < _SINGULAR:
            return
        cos4 = (dist * dist - d_se * d_se - d_ew * d_ew) / (2.0 * d_se * d_ew)
        if abs(cos4) > 1.0 + 1e-12:
            return  # out of reach
        q4_abs = _acos(cos4)
        u = sw / dist
        along = (d_se * d_se - d_ew * d_ew + dist * dist) / (2.0 * dist)
        # the elbow's distance from the S-W line, from the triangle's area
        # (not sqrt(d_se^2 - along^2), which loses half the digits near 0)
        radius = d_se * d_ew * math.sin(q4_abs) / dist
        ref = _swivel_reference(u)
        e = self.shoulder + along * u
        e = e + radius * (math.cos(swivel) * ref + math.sin(swivel) * np.cross(u, ref))
        z3 = (e - self.shoulder) / d_se
        bend = np.cross(z3, w - e)
        if np.linalg.norm(bend) < _SINGULAR:
            bend = self._straight_arm_bend(z3, seed, u, ref)
        bend = bend / np.linalg.norm(bend)
        for down in (False, True):
            if flag is not None and bool(flag & ELBOW_DOWN) != down:
                continue
            q4 = -q4_abs if down else q4_abs
            y3 = -bend if down else bend  # J4's axis; its sign follows q4's
            r03 = np.column_stack([np.cross(y3, z3), y3, z3])
            m47 = (r03 @ _ry(q4)).T @ rot @ self.tool_rot.T
            for back in (False, True):
                if flag is not None and bool(flag & SHOULDER_BACK) != back:
                    continue
                q1, q2, q3 = _euler_zyz(r03, back, seed[0])
                for flip in (False, True):
                    if flag is not None and bool(flag & WRIST_FLIP) != flip:
                        continue
                    q5, q6, q7 = _euler_zyz(m47, flip, seed[4])
                    yield np.array([q1, q2, q3, q4, q5, q6, q7])


class _Scara:
    """Closed form of scara4: axes Z, Z, linear, Z; both arm branches."""

    _AXES = ("RZ", "RZ", "PrismaticUnaligned", "RZ")

    def __init__(self, kin: Kinematics) -> None:
        pm = kin._pm
        _check_structure(pm, self._AXES)
        data = pm.createData()
        q0 = np.zeros(pm.nq)
        pin.framesForwardKinematics(pm, data, q0)
        o = [data.oMi[i].translation.copy() for i in range(pm.njoints)]
        flange = data.oMf[kin._fid]
        axis3 = np.asarray(pm.joints[3].extract().axis, dtype=float)
        ok = (
            _near0(o[1][:2])
            and _near0(o[2][1])
            and _near0(o[4][1])
            and _near0(flange.translation[:2] - o[4][:2])
            and _near0(axis3[:2])
        )
        if not ok:
            raise ValueError("scara4 URDF does not have the expected geometry")
        self.l1 = float(o[2][0])
        self.l2 = float(o[4][0] - o[2][0])
        self.z0 = float(flange.translation[2])
        self.dz_dq3 = float(axis3[2])
        self.yaw0 = _yaw(flange.homogeneous)

    def candidates(self, target: np.ndarray, seed: np.ndarray) -> Iterator[np.ndarray]:
        x, y, z = target[:3, 3]
        q3 = (z - self.z0) / self.dz_dq3
        yaw = _yaw(target)
        for q1, q2 in _planar_2r(x, y, self.l1, self.l2, seed[0]):
            yield np.array([q1, q2, q3, _wrap(yaw - self.yaw0 - q1 - q2)])


class _FiveAxis:
    """Closed form of five_axis: yaw, three pitches, roll (position + approach).

    The approach (tool Z) lies in the arm's vertical plane, so only targets
    whose approach, position and base axis are coplanar are reachable; the
    Newton check rejects the rest. The roll axis is free: it keeps the seed.
    """

    _AXES = ("RZ", "RY", "RY", "RY", "RZ")

    def __init__(self, kin: Kinematics) -> None:
        pm = kin._pm
        _check_structure(pm, self._AXES)
        data = pm.createData()
        pin.framesForwardKinematics(pm, data, np.zeros(pm.nq))
        o = [data.oMi[i].translation.copy() for i in range(pm.njoints)]
        flange = data.oMf[kin._fid]
        ok = all(_near0(v[:2]) for v in o[1:]) and _near0(flange.translation[:2])
        if not ok or not np.allclose(flange.rotation, np.eye(3), atol=1e-12):
            raise ValueError("five_axis URDF does not have the expected geometry")
        self.h = float(o[2][2])
        self.l2 = float(o[3][2] - o[2][2])
        self.l3 = float(o[4][2] - o[3][2])
        self.d_wrist = float(flange.translation[2] - o[4][2])

    def candidates(self, target: np.ndarray, seed: np.ndarray) -> Iterator[np.ndarray]:
        a = target[:3, 2]
        w = target[:3, 3] - self.d_wrist * a
        if math.hypot(a[0], a[1]) > _SINGULAR:
            headings = (math.atan2(a[1], a[0]),)
        elif math.hypot(w[0], w[1]) > _SINGULAR:
            headings = (math.atan2(w[1], w[0]),)
        else:
            headings = (seed[0],)
        for heading in headings:
            for q1 in (heading, heading + math.pi):
                c, s = math.cos(q1), math.sin(q1)
                r = w[0] * c + w[1] * s
                theta = math.atan2(a[0] * c + a[1] * s, a[2])  # pitch sum
                for q2, q3 in _planar_2r(w[2] - self.h, r, self.l2, self.l3, seed[1]):
                    yield np.array([q1, q2, q3, theta - q2 - q3, seed[4]])


_CLOSED_FORMS = {
    "full": _SixAxis,
    "full_elbow": _SevenAxis,
    "scara": _Scara,
    "position_approach": _FiveAxis,
}


# -------------------------------------------------------------------- helpers
def _planar_2r(
    x: float, y: float, l1: float, l2: float, q1_seed: float
) -> Iterator[tuple[float, float]]:
    """(q1, q2) of a planar 2R arm reaching (x, y): both elbows, none if out
    of reach. At the origin (only when l1 = l2) q1 keeps the seed."""
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if abs(c2) > 1.0 + 1e-12:
        return
    q2_abs = _acos(c2)
    for q2 in (q2_abs, -q2_abs):
        if math.hypot(x, y) < _SINGULAR:
            q1 = q1_seed
        else:
            q1 = math.atan2(y, x) - math.atan2(
                l2 * math.sin(q2), l1 + l2 * math.cos(q2)
            )
        yield q1, q2


def _swivel_scan(start: float) -> Iterator[float]:
    """Swivel angles from ``start`` outwards, alternately on either side."""
    yield start
    for k in range(1, int(math.pi / SWIVEL_SCAN_STEP_RAD) + 1):
        yield start + k * SWIVEL_SCAN_STEP_RAD
        yield start - k * SWIVEL_SCAN_STEP_RAD


def _acos(c: float) -> float:
    """acos for a straight or folded link pair: near |c| = 1 it snaps to 0 or
    pi, because rounding in c (1e-16) would otherwise turn into a 1e-8 rad
    bend and a position error that Newton steps at the singularity are slow
    to remove; the snap itself costs a position error below 1e-12 m."""
    if c > 1.0 - _STRAIGHT:
        return 0.0
    if c < -1.0 + _STRAIGHT:
        return math.pi
    return math.acos(c)


def _check_structure(pm: pin.Model, axes: tuple[str, ...]) -> None:
    kinds = tuple(pm.joints[i].shortname() for i in range(1, pm.njoints))
    if kinds != tuple(f"JointModel{a}" for a in axes):
        raise ValueError(f"closed-form IK needs joint axes {axes}, got {kinds}")
    for i in range(1, pm.njoints):
        if not np.allclose(pm.jointPlacements[i].rotation, np.eye(3), atol=1e-12):
            raise ValueError("closed-form IK needs joint frames without rotation")


def _near0(v: np.ndarray | float) -> bool:
    return bool(np.all(np.abs(v) < 1e-12))


def _pose(t: np.ndarray) -> np.ndarray:
    arr = np.array(t, dtype=float)  # a copy: callers keep theirs
    if arr.shape == (3, 4):
        arr = np.vstack([arr, [0.0, 0.0, 0.0, 1.0]])
    if arr.shape != (4, 4):
        raise ValueError(f"a pose is a 4x4 (or 3x4) matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("a pose must be finite")
    return arr


def _nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation matrix nearest m (Frobenius norm), by SVD."""
    u, _, vt = np.linalg.svd(m)
    if np.linalg.det(u @ vt) < 0.0:
        u[:, -1] = -u[:, -1]
    return u @ vt


def _wrap(a: float) -> float:
    return (a + math.pi) % _TWO_PI - math.pi


def _yaw(t: np.ndarray) -> float:
    return math.atan2(t[1, 0], t[0, 0])


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    return math.atan2(float(np.linalg.norm(np.cross(a, b))), float(a @ b))


def _rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation vector (world) of the shortest rotation taking unit a to b."""
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    angle = math.atan2(s, float(a @ b))
    if s < _SINGULAR:
        if angle < 1.0:
            return np.zeros(3)
        # opposite: any axis across a will do; take the least aligned one
        axis = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
        s = float(np.linalg.norm(axis))
    return axis * (angle / s)


def _swivel_reference(u: np.ndarray) -> np.ndarray:
    """Unit vector across the S-W line u that marks swivel angle 0."""
    for ref in (np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])):
        v = ref - (ref @ u) * u
        norm = float(np.linalg.norm(v))
        if norm > SWIVEL_VERTICAL_TOLERANCE:
            return v / norm
    raise AssertionError("u cannot be parallel to both Z and X")


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _euler_zyz(m: np.ndarray, negative: bool, a_seed: float) -> tuple[float, ...]:
    """(a, b, c) with m = Rz(a) Ry(b) Rz(c); sin(b) < 0 when ``negative``.

    At sin(b) = 0 only a + c (or c - a) is defined; a keeps the seed's value.
    """
    sb = math.hypot(m[0, 2], m[1, 2])
    if sb < _SINGULAR:
        if m[2, 2] > 0.0:  # Rz(a + c)
            return a_seed, 0.0, math.atan2(m[1, 0], m[0, 0]) - a_seed
        r = _ry(math.pi).T @ m  # Rz(a) Ry(pi) = Ry(pi) Rz(-a): r = Rz(c - a)
        return a_seed, math.pi, math.atan2(r[1, 0], r[0, 0]) + a_seed
    s = -1.0 if negative else 1.0
    b = math.atan2(s * sb, m[2, 2])
    a = math.atan2(s * m[1, 2], s * m[0, 2])
    c = math.atan2(s * m[2, 1], -s * m[2, 0])
    return a, b, c


def _euler_xyx(m: np.ndarray, negative: bool, a_seed: float) -> tuple[float, ...]:
    """(a, b, c) with m = Rx(a) Ry(b) Rx(c); sin(b) < 0 when ``negative``."""
    sb = math.hypot(m[1, 0], m[2, 0])
    if sb < _SINGULAR:
        if m[0, 0] > 0.0:  # Rx(a + c)
            return a_seed, 0.0, math.atan2(m[2, 1], m[1, 1]) - a_seed
        r = _ry(math.pi).T @ m  # Rx(a) Ry(pi) = Ry(pi) Rx(-a): r = Rx(c - a)
        return a_seed, math.pi, math.atan2(r[2, 1], r[1, 1]) + a_seed
    s = -1.0 if negative else 1.0
    b = math.atan2(s * sb, m[0, 0])
    a = math.atan2(s * m[1, 0], -s * m[2, 0])
    c = math.atan2(s * m[0, 1], s * m[0, 2])
    return a, b, c
