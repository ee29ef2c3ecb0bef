"""The reference arm's models: load one by name from its URDF and TOML.

Each model is two data files in ``models/``: ``<name>.urdf`` holds the geometry
and, per joint, ``<limit lower upper velocity effort>``; ``<name>.toml`` holds
the figures URDF has no place for (maker strings, home posture, acceleration
times, Cartesian speeds, the default Cartesian soft-limit box, the task).
Every number lives in exactly one of the two; ``models/README.md`` lists them.
"""

from __future__ import annotations

import math
import pathlib
import re
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

MODELS_DIR = pathlib.Path(__file__).with_name("models")
MODEL_NAMES: tuple[str, ...] = (
    "six_axis",
    "one_axis",
    "two_axis",
    "three_axis",
    "scara4",
    "five_axis",
    "seven_axis",
)
DEFAULT_MODEL = "six_axis"
GRIPPER_JOINT = "gripper_joint"
BASE_LINK = "base_link"
FLANGE_LINK = "flange"
TASKS: tuple[str, ...] = (
    "x",
    "xy",
    "xyz",
    "scara",
    "position_approach",
    "full",
    "full_elbow",
)
_ARM_JOINT = re.compile(r"joint(\d+)")


class ModelError(ValueError):
    """A model that does not exist or whose files are inconsistent."""


@dataclass(frozen=True)
class GripperSpec:
    joint_name: str
    closed_m: float  # position at 0 %
    open_m: float  # position at 100 %
    max_speed_m_s: float
    min_accel_time_s: float


@dataclass(frozen=True)
class ArmModel:
    name: str
    manufacturer: str  # ManipInfo.manufactur
    type_name: str  # ManipInfo.type
    urdf_path: pathlib.Path
    joint_names: tuple[str, ...]  # arm axes only, J1..Jn
    joint_kinds: tuple[str, ...]  # "revolute" | "prismatic" per arm axis
    lower: tuple[float, ...]  # hard limits (rad | m)
    upper: tuple[float, ...]
    max_speed: tuple[float, ...]  # rated speed per axis (rad/s | m/s)
    min_accel_time_s: float
    home: tuple[float, ...]
    max_speed_cartesian: tuple[float, float]  # (m/s, rad/s)
    min_accel_time_cartesian_s: float
    # maker default soft-limit box (lower, upper) for x, y, z in m
    cartesian_box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    task: str
    gripper: GripperSpec | None

    @property
    def axis_num(self) -> int:
        return len(self.joint_names)


@dataclass(frozen=True)
class _UrdfJoint:
    name: str
    kind: str
    lower: float
    upper: float
    velocity: float


def load_model(name: str = DEFAULT_MODEL, gripper: bool = True) -> ArmModel:
    """The model called ``name``; ``gripper=False`` leaves its gripper off."""
    if name not in MODEL_NAMES:
        raise ModelError(
            f"unknown arm model {name!r}; known models: {', '.join(MODEL_NAMES)}"
        )
    urdf_path = MODELS_DIR / f"{name}.urdf"
    toml_path = MODELS_DIR / f"{name}.toml"
    joints = _read_urdf_joints(urdf_path)
    extra = _read_toml(toml_path)
    arm = sorted(
        (j for j in joints.values() if _ARM_JOINT.fullmatch(j.name)),
        key=lambda j: int(j.name[len("joint") :]),
    )
    expected = [f"joint{i}" for i in range(1, len(arm) + 1)]
    if not arm or [j.name for j in arm] != expected:
        raise ModelError(f"{urdf_path}: arm joints must be joint1..jointN")
    try:
        model = _build(name, urdf_path, arm, joints, extra, gripper)
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ModelError):
            raise
        raise ModelError(f"{toml_path}: bad or missing entry: {exc}") from exc
    _validate(model)
    return model


def _build(
    name: str,
    urdf_path: pathlib.Path,
    arm: list[_UrdfJoint],
    joints: dict[str, _UrdfJoint],
    extra: dict[str, Any],
    with_gripper: bool,
) -> ArmModel:
    speed_c = extra["max_speed_cartesian"]
    box = extra["cartesian_box"]
    grip: GripperSpec | None = None
    if with_gripper:
        g = joints.get(GRIPPER_JOINT)
        if g is None or g.kind != "prismatic":
            raise ModelError(f"{urdf_path}: no prismatic {GRIPPER_JOINT}")
        grip = GripperSpec(
            joint_name=g.name,
            closed_m=g.lower,
            open_m=g.upper,
            max_speed_m_s=g.velocity,
            min_accel_time_s=float(extra["gripper"]["min_accel_time_s"]),
        )
    return ArmModel(
        name=name,
        manufacturer=str(extra["manufacturer"]),
        type_name=str(extra["type_name"]),
        urdf_path=urdf_path,
        joint_names=tuple(j.name for j in arm),
        joint_kinds=tuple(j.kind for j in arm),
        lower=tuple(j.lower for j in arm),
        upper=tuple(j.upper for j in arm),
        max_speed=tuple(j.velocity for j in arm),
        min_accel_time_s=float(extra["min_accel_time_s"]),
        home=tuple(float(v) for v in extra["home"]),
        max_speed_cartesian=(
            float(speed_c["translation_m_s"]),
            float(speed_c["rotation_rad_s"]),
        ),
        min_accel_time_cartesian_s=float(extra["min_accel_time_cartesian_s"]),
        cartesian_box=tuple(
            (float(box[k][0]), float(box[k][1])) for k in ("x_m", "y_m", "z_m")
        ),  # type: ignore[arg-type]
        task=str(extra["task"]),
        gripper=grip,
    )


def _read_urdf_joints(path: pathlib.Path) -> dict[str, _UrdfJoint]:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ModelError(f"cannot read {path}: {exc}") from exc
    joints: dict[str, _UrdfJoint] = {}
    for el in root.iter("joint"):
        kind = el.get("type", "")
        if kind not in ("revolute", "prismatic"):
            continue
        limit = el.find("limit")
        if limit is None:
            raise ModelError(f"{path}: joint {el.get('name')} has no <limit>")
        joints[el.get("name", "")] = _UrdfJoint(
            name=el.get("name", ""),
            kind=kind,
            lower=float(limit.get("lower", "nan")),
            upper=float(limit.get("upper", "nan")),
            velocity=float(limit.get("velocity", "nan")),
        )
    return joints


def _read_toml(path: pathlib.Path) -> dict[str, Any]:
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ModelError(f"cannot read {path}: {exc}") from exc


def _validate(m: ArmModel) -> None:
    """Refuse a model whose files contradict each other."""
    where = f"model {m.name}"
    if not m.manufacturer or not m.type_name:
        raise ModelError(f"{where}: manufacturer and type_name must be non-empty")
    if m.task not in TASKS:
        raise ModelError(f"{where}: task {m.task!r} is not one of {TASKS}")
    if len(m.home) != m.axis_num:
        raise ModelError(f"{where}: home has {len(m.home)} values, not {m.axis_num}")
    for i, (lo, up, v, h) in enumerate(
        zip(m.lower, m.upper, m.max_speed, m.home, strict=True), 1
    ):
        if not (math.isfinite(lo) and math.isfinite(up) and lo < up):
            raise ModelError(f"{where}: joint{i} limits [{lo}, {up}] are invalid")
        if not (math.isfinite(v) and v > 0):
            raise ModelError(f"{where}: joint{i} velocity {v} must be positive")
        if not lo < h < up:
            raise ModelError(f"{where}: home of joint{i} ({h}) is not inside limits")
    positive = [m.min_accel_time_s, m.min_accel_time_cartesian_s]
    positive += list(m.max_speed_cartesian)
    if m.gripper is not None:
        positive += [m.gripper.max_speed_m_s, m.gripper.min_accel_time_s]
        if not m.gripper.closed_m < m.gripper.open_m:
            raise ModelError(f"{where}: gripper closed must be below open")
    if not all(math.isfinite(v) and v > 0 for v in positive):
        raise ModelError(f"{where}: speeds and acceleration times must be positive")
    for axis, (lo, up) in zip("xyz", m.cartesian_box, strict=True):
        if not lo < up:
            raise ModelError(f"{where}: cartesian_box {axis} [{lo}, {up}] is empty")
