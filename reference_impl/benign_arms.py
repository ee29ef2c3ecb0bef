"""Conformant arm configurations, drawn at random: the benign-arm generator.

``benign_arms()`` is a Hypothesis strategy of :class:`BenignArm`: one of the
reference's models, with or without its gripper, configured the many ways a
real arm may differ from the bundled reference and still follow the spec
(issue 19). Every dimension is made real in the most honest way for it:

- a property of the arm is a serve option of ``reference_impl.server``: the
  model and gripper, the command cycle (a whole number of ms, as ManipInfo
  reports it), the queue depth, encoder noise (seeded), the acknowledgement
  latency of motion commands and the lag of the state bits;
- a setting the spec gives an operation for is set through CORBA before the
  run, as a client would (:func:`settings_calls`): minimum acceleration times,
  maximum speeds, home (and a move there, so the run starts at it), joint soft
  limits narrowed around that start pose, base and control-point offsets;
- the network in between is a forwarding stage with latency and jitter
  (``reference_impl.delay_link``);
- what a maker documents goes into the run's profile (:func:`profile_toml`):
  the feedback noise and the queue depth.

Where a range of issue 19 cannot be had as asked, the draw says so here:

- minimum acceleration times are drawn from the model's rated minimum (0.1 s
  for every model; the arm refuses less, as MID.ACCEL.1 allows) to 2 s, not
  from 0.05 s;
- the state bits lag by 0 to ``MAX_STATE_LAG_CYCLES`` cycles, sampled once a
  cycle (so up to one cycle more): the spec gives no figure; the suite allows
  5 cycles (``conformance/spec/tolerances.py``, STATE_LAG_CYCLES), and a unit
  test holds this draw inside it;
- offsets only turn about the axes the arm's task controls: prismatic arms
  (tasks x, xy, xyz) get translations only; SCARA and five-axis arms turn
  about Z only (a tool offset off the axis an arm cannot turn about makes the
  control point depend on an angle no Cartesian target sets); six- and
  seven-axis arms any way.

The suite never imports this module; the harness that serves a drawn arm is
``reference_impl.benign_harness``.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from hypothesis import strategies as st

from reference_impl.models import MODEL_NAMES, ArmModel, load_model

# -- the ranges of the draw (issue 19 item 1) ---------------------------------
MIN_CMD_CYCLE_MS = 1
MAX_CMD_CYCLE_MS = 10
MIN_QUEUE_DEPTH = 1
MAX_QUEUE_DEPTH = 16
MIN_ACCEL_TIME_FLOOR_S = 0.05
MAX_MIN_ACCEL_TIME_S = 2.0
MIN_SPEED_SHARE = 0.1
MAX_SPEED_SHARE = 1.0
MAX_FEEDBACK_NOISE_RAD = 1e-4
MAX_ACK_LATENCY_MS = 20.0
# The suite allows STATE_LAG_CYCLES = 5; sampling adds up to one cycle.
MAX_STATE_LAG_CYCLES = 4
MAX_LINK_LATENCY_MS = 5.0
MAX_LINK_JITTER_MS = 2.0
MAX_SEED = 2**32 - 1
# The fast draw (``fast=True``: the default pytest tier, within CI's time):
# the slow dimensions narrowed, every other one drawn in full.
FAST_MAX_MIN_ACCEL_TIME_S = 0.3
FAST_MIN_SPEED_SHARE = 0.5
# Home: each axis this far from the model's home (rad for rotary axes, m for
# linear ones), never closer than the margin to a hard limit.
HOME_SHIFT_RAD = (0.05, 0.3)
HOME_SHIFT_M = (0.01, 0.05)
HOME_LIMIT_MARGIN_RAD = 0.1
HOME_LIMIT_MARGIN_M = 0.02
# Soft limits: each side keeps this share of the room between the start pose
# and the hard limit, but at least the minimum room (rad or m).
SOFT_ROOM_SHARE = (0.3, 1.0)
SOFT_MIN_ROOM_RAD = 0.3
SOFT_MIN_ROOM_M = 0.05
# Offsets: angles (deg) and translations (m) of the base and the tool.
BASE_ANGLE_DEG = (2.0, 15.0)
BASE_SHIFT_M = (0.005, 0.05)
BASE_SHIFT_PRISMATIC_M = (0.005, 0.02)
TOOL_ANGLE_DEG = (2.0, 30.0)
TOOL_SHIFT_M = (0.005, 0.05)
TOOL_LENGTH_M = (0.01, 0.15)
TOOL_SHIFT_PRISMATIC_M = (0.005, 0.02)

# A drawn rotation axis shorter than this is leant on Z before normalising.
MIN_AXIS_NORM = 0.1

PRISMATIC_TASKS = ("x", "xy", "xyz")
Z_ONLY_TASKS = ("scara", "position_approach")

HgRows = tuple[tuple[float, float, float, float], ...]


class ConfigError(ValueError):
    """A configuration that is not a drawn arm (a bad file or value)."""


@dataclass(frozen=True)
class BenignArm:
    """One drawn arm: everything needed to serve it and to judge it."""

    model: str
    gripper: bool
    cmd_cycle_ms: int
    queue_depth: int
    feedback_noise_rad: float
    ack_latency_ms: float
    state_lag_cycles: int
    noise_seed: int
    link_latency_ms: float
    link_jitter_ms: float
    link_seed: int
    min_accel_time_joint_s: float
    min_accel_time_cartesian_s: float
    max_speed_joint: tuple[float, ...]  # rad/s or m/s per arm axis
    max_speed_translation_m_s: float
    max_speed_rotation_rad_s: float
    home: tuple[float, ...]
    soft_limits: tuple[tuple[float, float], ...]  # (lower, upper) per arm axis
    base_offset: HgRows
    control_point_offset: HgRows

    def to_json(self) -> str:
        return json.dumps(asdict(self), separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> BenignArm:
        """The arm a :meth:`to_json` text describes (ConfigError if not)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"not JSON: {exc}") from None
        if not isinstance(data, dict):
            raise ConfigError("not a JSON object")
        names = {f.name for f in fields(cls)}
        if set(data) != names:
            missing, extra = names - set(data), set(data) - names
            raise ConfigError(
                f"keys differ: missing {sorted(missing)}, unknown {sorted(extra)}"
            )

        def tuples(value: Any) -> Any:
            return tuple(tuples(v) for v in value) if isinstance(value, list) else value

        arm = cls(**{k: tuples(v) for k, v in data.items()})
        arm.check()
        return arm

    def check(self) -> None:
        """ConfigError unless every value lies where the generator draws it."""
        if self.model not in MODEL_NAMES:
            raise ConfigError(f"unknown model {self.model!r}")
        model = load_model(self.model, gripper=self.gripper)
        n = model.axis_num

        def within(what: str, value: Any, lo: float, hi: float) -> None:
            if not (
                isinstance(value, (int, float))
                and math.isfinite(value)
                and lo <= value <= hi
            ):
                raise ConfigError(f"{what} = {value!r} is outside {lo:g} to {hi:g}")

        within("cmd_cycle_ms", self.cmd_cycle_ms, MIN_CMD_CYCLE_MS, MAX_CMD_CYCLE_MS)
        within("queue_depth", self.queue_depth, MIN_QUEUE_DEPTH, MAX_QUEUE_DEPTH)
        within("feedback_noise_rad", self.feedback_noise_rad, 0, MAX_FEEDBACK_NOISE_RAD)
        within("ack_latency_ms", self.ack_latency_ms, 0, MAX_ACK_LATENCY_MS)
        within("state_lag_cycles", self.state_lag_cycles, 0, MAX_STATE_LAG_CYCLES)
        within("link_latency_ms", self.link_latency_ms, 0, MAX_LINK_LATENCY_MS)
        within("link_jitter_ms", self.link_jitter_ms, 0, MAX_LINK_JITTER_MS)
        for name in ("noise_seed", "link_seed"):
            within(name, getattr(self, name), 0, MAX_SEED)
        floor = min_accel_floor_s(model)
        for name in ("min_accel_time_joint_s", "min_accel_time_cartesian_s"):
            within(name, getattr(self, name), floor, MAX_MIN_ACCEL_TIME_S)
        if len(self.max_speed_joint) != n or len(self.home) != n:
            raise ConfigError(f"max_speed_joint and home need {n} values")
        if len(self.soft_limits) != n:
            raise ConfigError(f"soft_limits needs {n} ranges")
        for i, (v, rated) in enumerate(
            zip(self.max_speed_joint, model.max_speed, strict=True)
        ):
            within(f"max_speed_joint[J{i + 1}]", v, MIN_SPEED_SHARE * rated, rated)
        rated_t, rated_r = model.max_speed_cartesian
        within(
            "max_speed_translation_m_s",
            self.max_speed_translation_m_s,
            MIN_SPEED_SHARE * rated_t,
            rated_t,
        )
        within(
            "max_speed_rotation_rad_s",
            self.max_speed_rotation_rad_s,
            MIN_SPEED_SHARE * rated_r,
            rated_r,
        )
        for i, ((lo, up), h, hard_lo, hard_up) in enumerate(
            zip(self.soft_limits, self.home, model.lower, model.upper, strict=True)
        ):
            if not hard_lo <= lo <= h <= up <= hard_up:
                raise ConfigError(
                    f"J{i + 1}: soft limits [{lo}, {up}] must hold home {h} and "
                    f"lie inside the hard limits [{hard_lo}, {hard_up}]"
                )
        for name in ("base_offset", "control_point_offset"):
            rows = np.asarray(getattr(self, name), dtype=float)
            if rows.shape != (3, 4) or not np.all(np.isfinite(rows)):
                raise ConfigError(f"{name} must be 3 rows of 4 finite values")
            rotation = rows[:, :3]
            if np.max(np.abs(rotation.T @ rotation - np.eye(3))) > 1e-9:
                raise ConfigError(f"{name}: the rotation is not orthonormal")

    def describe(self) -> str:
        """One line: what makes this arm differ from the bundled reference."""
        speeds = ", ".join(f"{v:.3g}" for v in self.max_speed_joint)
        return (
            f"{self.model} {'with' if self.gripper else 'without'} gripper, "
            f"cmdCycle {self.cmd_cycle_ms} ms, queue {self.queue_depth}, "
            f"min accel {self.min_accel_time_joint_s:.3g} s joint / "
            f"{self.min_accel_time_cartesian_s:.3g} s Cartesian, max speed "
            f"[{speeds}] rad/s|m/s, {self.max_speed_translation_m_s:.3g} m/s, "
            f"{self.max_speed_rotation_rad_s:.3g} rad/s, noise "
            f"{self.feedback_noise_rad:.3g} rad p-p, "
            f"ack +{self.ack_latency_ms:.3g} ms, "
            f"state lag {self.state_lag_cycles} cycles, link "
            f"+{self.link_latency_ms:.3g} ms (jitter {self.link_jitter_ms:.3g} ms), "
            f"home [{', '.join(f'{v:.3g}' for v in self.home)}]"
        )


def min_accel_floor_s(model: ArmModel) -> float:
    """The shortest minimum acceleration time the draw may set on ``model``:
    0.05 s, or the model's rated minimum where that is longer."""
    return max(
        MIN_ACCEL_TIME_FLOOR_S,
        model.min_accel_time_s,
        model.min_accel_time_cartesian_s,
    )


def _hg(rotation: np.ndarray, translation: np.ndarray) -> HgRows:
    rows = np.hstack([rotation, translation.reshape(3, 1)])
    return tuple(tuple(float(v) for v in row) for row in rows)  # type: ignore[return-value]


def _rotation(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    """Rodrigues: the rotation by ``angle_rad`` about the unit ``axis``."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle_rad) * k + (1 - math.cos(angle_rad)) * (k @ k)


def _signed(draw: Any, bounds: tuple[float, float]) -> float:
    magnitude = draw(st.floats(*bounds))
    return magnitude if draw(st.booleans()) else -magnitude


def _unit_axis(draw: Any) -> np.ndarray:
    axis = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)])
    if np.linalg.norm(axis) < MIN_AXIS_NORM:
        axis[2] += 1.0  # too short to give a direction: lean it on Z
    return axis / np.linalg.norm(axis)


def _offset(draw: Any, task: str, tool: bool) -> HgRows:
    """A non-identity base (``tool`` False) or control-point offset."""
    if task in PRISMATIC_TASKS:
        bounds = TOOL_SHIFT_PRISMATIC_M if tool else BASE_SHIFT_PRISMATIC_M
        shift = np.array([_signed(draw, bounds) for _ in range(3)])
        return _hg(np.eye(3), shift)
    angle_deg = TOOL_ANGLE_DEG if tool else BASE_ANGLE_DEG
    angle = math.radians(_signed(draw, angle_deg))
    if task in Z_ONLY_TASKS:
        axis = np.array([0.0, 0.0, 1.0])
    else:
        axis = _unit_axis(draw)
    shift_bounds = TOOL_SHIFT_M if tool else BASE_SHIFT_M
    if tool and task == "position_approach":
        # Along the tool's Z only: the arm cannot turn about its tool X.
        shift = np.array([0.0, 0.0, draw(st.floats(*TOOL_LENGTH_M))])
    elif tool:
        shift = np.array(
            [
                _signed(draw, shift_bounds),
                _signed(draw, shift_bounds),
                draw(st.floats(*TOOL_LENGTH_M)),
            ]
        )
    else:
        shift = np.array([_signed(draw, shift_bounds) for _ in range(3)])
    return _hg(_rotation(axis, angle), shift)


def _home_and_limits(
    draw: Any, model: ArmModel
) -> tuple[tuple[float, ...], tuple[tuple[float, float], ...]]:
    home, limits = [], []
    for kind, base, lo, up in zip(
        model.joint_kinds, model.home, model.lower, model.upper, strict=True
    ):
        linear = kind == "prismatic"
        shift = _signed(draw, HOME_SHIFT_M if linear else HOME_SHIFT_RAD)
        margin = HOME_LIMIT_MARGIN_M if linear else HOME_LIMIT_MARGIN_RAD
        h = min(max(base + shift, lo + margin), up - margin)
        min_room = SOFT_MIN_ROOM_M if linear else SOFT_MIN_ROOM_RAD
        rooms = []
        for room in (h - lo, up - h):
            share = draw(st.floats(*SOFT_ROOM_SHARE))
            rooms.append(min(room, max(min_room, share * room)))
        home.append(float(h))
        # Clamped: h - (h - lo) may round to just past the hard limit.
        limits.append((float(max(lo, h - rooms[0])), float(min(up, h + rooms[1]))))
    return tuple(home), tuple(limits)


@st.composite
def benign_arms(
    draw: Any,
    models: tuple[str, ...] = MODEL_NAMES,
    grippers: tuple[bool, ...] = (True, False),
    fast: bool = False,
) -> BenignArm:
    """A conformant arm configuration (see the module docstring), of one of
    ``models``, with a gripper or without as ``grippers`` allow. ``fast``
    narrows the dimensions that make a run long (minimum acceleration times
    up to FAST_MAX_MIN_ACCEL_TIME_S, maximum speeds from FAST_MIN_SPEED_SHARE
    of the model's) and draws every other one in full."""
    max_accel_s = FAST_MAX_MIN_ACCEL_TIME_S if fast else MAX_MIN_ACCEL_TIME_S
    min_share = FAST_MIN_SPEED_SHARE if fast else MIN_SPEED_SHARE
    name = draw(st.sampled_from(models))
    gripper = draw(st.sampled_from(grippers))
    model = load_model(name, gripper=gripper)
    floor = min_accel_floor_s(model)
    shares = [draw(st.floats(min_share, MAX_SPEED_SHARE)) for _ in model.max_speed]
    rated_t, rated_r = model.max_speed_cartesian
    home, limits = _home_and_limits(draw, model)
    seeds = st.integers(0, MAX_SEED)
    arm = BenignArm(
        model=name,
        gripper=gripper,
        cmd_cycle_ms=draw(st.integers(MIN_CMD_CYCLE_MS, MAX_CMD_CYCLE_MS)),
        queue_depth=draw(st.integers(MIN_QUEUE_DEPTH, MAX_QUEUE_DEPTH)),
        feedback_noise_rad=draw(
            st.one_of(st.just(0.0), st.floats(0.0, MAX_FEEDBACK_NOISE_RAD))
        ),
        ack_latency_ms=draw(st.floats(0.0, MAX_ACK_LATENCY_MS)),
        state_lag_cycles=draw(st.integers(0, MAX_STATE_LAG_CYCLES)),
        noise_seed=draw(seeds),
        link_latency_ms=draw(st.floats(0.0, MAX_LINK_LATENCY_MS)),
        link_jitter_ms=draw(st.floats(0.0, MAX_LINK_JITTER_MS)),
        link_seed=draw(seeds),
        min_accel_time_joint_s=draw(st.floats(floor, max_accel_s)),
        min_accel_time_cartesian_s=draw(st.floats(floor, max_accel_s)),
        max_speed_joint=tuple(
            float(s * v) for s, v in zip(shares, model.max_speed, strict=True)
        ),
        max_speed_translation_m_s=draw(
            st.floats(min_share * rated_t, MAX_SPEED_SHARE * rated_t)
        ),
        max_speed_rotation_rad_s=draw(
            st.floats(min_share * rated_r, MAX_SPEED_SHARE * rated_r)
        ),
        home=home,
        soft_limits=limits,
        base_offset=_offset(draw, model.task, tool=False),
        control_point_offset=_offset(draw, model.task, tool=True),
    )
    return arm


def stratum(index: int) -> tuple[str, bool]:
    """The model and gripper of the ``index``-th arm of :func:`draw_arms`:
    every model in turn, with its gripper, then every model without."""
    return (
        MODEL_NAMES[index % len(MODEL_NAMES)],
        (index // len(MODEL_NAMES)) % 2 == 0,
    )


def draw_arms(seed: int, count: int, fast: bool = False) -> list[BenignArm]:
    """``count`` arms drawn by Hypothesis from ``seed``: the same list for
    the same (seed, count) and Hypothesis version, whatever else the process
    imported (:func:`_without_local_constants`). The model and gripper go
    in turn (:func:`stratum`), so that every pair comes within 14 arms
    (Hypothesis alone favours some); each pair's arms are one Hypothesis run
    of their own, seeded by ``seed`` and the pair. ``fast``: see
    :func:`benign_arms`."""
    strata = 2 * len(MODEL_NAMES)
    per_stratum = -(-count // strata)
    with _without_local_constants():
        drawn = [
            _draw_stratum(seed * strata + index, *stratum(index), per_stratum, fast)
            for index in range(min(count, strata))
        ]
    return [drawn[i % strata][i // strata] for i in range(count)]


@contextlib.contextmanager
def _without_local_constants() -> Iterator[None]:
    """Hypothesis (since 6.131) mixes into its draws, now and then, constants
    it finds in the source of every local module imported so far: the same
    seed drew another arm 32 in the sweep's process than in pytest's, and
    another again after an unrelated edit of the suite. This pins that pool
    empty while drawing (Hypothesis's own constants stay). It is an internal
    of Hypothesis, so it is guarded: where it is missing, nothing is pinned,
    and ``test_benign_arm_draws`` says so."""
    try:
        from hypothesis.internal.conjecture import providers

        original = providers._get_local_constants
        empty = providers.Constants()
        cache = providers.CONSTANTS_CACHE.cache
    except (ImportError, AttributeError):
        yield
        return
    providers._get_local_constants = lambda: empty
    cache.clear()
    try:
        yield
    finally:
        providers._get_local_constants = original
        cache.clear()


def _draw_stratum(
    seed: int, model: str, gripper: bool, count: int, fast: bool
) -> list[BenignArm]:
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis import seed as with_seed

    found: list[BenignArm] = []

    @with_seed(seed)
    @settings(
        max_examples=count + 1,
        database=None,
        deadline=None,
        phases=(Phase.generate,),
        suppress_health_check=list(HealthCheck),
    )
    @given(arm=benign_arms(models=(model,), grippers=(gripper,), fast=fast))
    def collect(arm: BenignArm) -> None:
        found.append(arm)

    collect()
    # The first is the simplest (every range at its low end), whatever the
    # seed: left out, so that another seed draws other arms.
    return found[1 : count + 1]


# -- what a run needs besides the serve options --------------------------------


def serve_args(arm: BenignArm) -> list[str]:
    """The options of ``jara-conform serve`` (``python -m reference_impl``)
    for the properties of the arm."""
    args = [
        "--model",
        arm.model,
        "--cmd-cycle-ms",
        str(arm.cmd_cycle_ms),
        "--queue-depth",
        str(arm.queue_depth),
        "--feedback-noise-rad",
        repr(arm.feedback_noise_rad),
        "--ack-latency-ms",
        repr(arm.ack_latency_ms),
        "--state-lag-cycles",
        str(arm.state_lag_cycles),
        "--seed",
        str(arm.noise_seed),
    ]
    return args if arm.gripper else [*args, "--no-gripper"]


def link_args(arm: BenignArm) -> list[str]:
    """The options of ``python -m reference_impl.delay_link`` for its link."""
    return [
        "--latency-ms",
        repr(arm.link_latency_ms),
        "--jitter-ms",
        repr(arm.link_jitter_ms),
        "--seed",
        str(arm.link_seed),
    ]


def profile_toml(arm: BenignArm) -> str:
    """The vendor profile of the arm: what its maker documents."""
    noise = max(arm.feedback_noise_rad, DEFAULT_NOISE_DECLARED_RAD)
    return (
        "# A drawn benign arm (reference_impl/benign_arms.py): what its maker\n"
        "# documents. Feedback noise: peak-to-peak, rad or m.\n"
        f'name = "benign-{arm.model}"\n'
        f'extends = "{"full" if arm.gripper else "no-gripper"}"\n'
        f"queue_depth = {arm.queue_depth}\n"
        f"feedback_noise = {noise!r}\n"
    )


# The suite's own default (spec COMMON.FB.2: 1e-6 rad or m): a noiseless arm
# declares that.
DEFAULT_NOISE_DECLARED_RAD = 1e-6
