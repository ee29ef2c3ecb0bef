"""The pictures of report.html: what a motion case saw, as inline SVG.

For one case, from its records (calls and samples, the ``to_json`` forms):

- joint positions against time, with each commanded joint target dashed;
- joint speed as a share of each axis's maximum, against the speed ratio set;
- the Cartesian path (two projections) against the ideal line or arc;
- the state bits over time;
- for a servo-level arm's data ports, each axis's commanded position (dashed)
  against its feedback over time.

Samples of the motion sampler are used where the case has them; otherwise
the case's own getter calls (``getFeedbackPosJoint``, ``getFeedbackPosCartesian``,
``getState``) are the samples. Speeds here are for the eye only (a windowed
fit over a few samples): the verdicts come from the cases, never from here.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field

import matplotlib

matplotlib.use("Agg")  # no display: render to SVG text only

import matplotlib.pyplot as plt  # noqa: E402 - after choosing the backend
import numpy as np  # noqa: E402

from conformance.report.mcap_trace import carpos_translation
from conformance.spec.vocabulary import (
    JOINT_MOTION_OPERATIONS,
    MOTION_OPERATIONS,
    STATE_BITS,
)

FIGURE_WIDTH_IN = 9.0
PANEL_HEIGHT_IN = 2.3
MAX_POINTS_PER_LINE = 600  # more are thinned: the picture stays light
SPEED_FIT_WINDOW_SAMPLES = 5  # samples in each display fit of a speed
MIN_SAMPLES_FOR_SPEED = SPEED_FIT_WINDOW_SAMPLES + 2
MIN_STATE_READINGS = 3
ARC_POINTS = 120
PERCENT = 100.0

_CARTESIAN_PATH_OPS = (
    "moveLinearCartesianAbs",
    "moveCircularCartesianAbs",
    "movePTPCartesianAbs",
)


@dataclass
class Plot:
    title: str
    svg: str


@dataclass
class CaseSeries:
    """The time series of one case, times in s from the case's first record."""

    joint_t: list[float] = field(default_factory=list)
    joint_q: list[list[float]] = field(default_factory=list)
    joint_targets: list[tuple[float, list[float]]] = field(default_factory=list)
    cart_t: list[float] = field(default_factory=list)
    cart_xyz: list[list[float]] = field(default_factory=list)
    ideal_paths: list[tuple[str, list[list[float]]]] = field(default_factory=list)
    state_t: list[float] = field(default_factory=list)
    state_v: list[int] = field(default_factory=list)
    max_speed_joint: list[float] | None = None
    speed_ratio_percent: float | None = None
    moved: bool = False
    source: str = ""  # "samples" or "getter calls"
    # Data ports (spec section 4): when the suite sent or received each value.
    port_cmd_t: list[float] = field(default_factory=list)
    port_cmd_q: list[list[float]] = field(default_factory=list)
    port_fb_t: list[float] = field(default_factory=list)
    port_fb_q: list[list[float]] = field(default_factory=list)


def _numbers(value) -> list[float] | None:
    if (
        isinstance(value, list)
        and value
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        return [float(v) for v in value]
    return None


def _latest_settings(context: list[dict]) -> tuple[list[float] | None, float | None]:
    """Max joint speeds and speed ratio in force, from the calls before."""
    max_speed, ratio = None, None
    for rec in context:
        if rec.get("type") != "call" or rec.get("code") != 0:
            continue
        if rec["op"] == "getMaxSpeedJoint" and rec.get("outs"):
            max_speed = _numbers(rec["outs"][0]) or max_speed
        elif rec["op"] == "setMaxSpeedJoint" and rec.get("args"):
            max_speed = _numbers(rec["args"][0]) or max_speed
        elif rec["op"] == "setSpeedJoint" and rec.get("args"):
            if isinstance(rec["args"][0], (int, float)):
                ratio = float(rec["args"][0])
    return max_speed, ratio


def series_of(records: list[dict], context: list[dict] = ()) -> CaseSeries:
    """The series of one case's ``records``; ``context`` are the run's records
    before the case (where the speed limits in force were read or set)."""
    out = CaseSeries()
    if not records:
        return out
    t0 = min(r.get("t_start", r.get("t", math.inf)) for r in records)
    samples = [r for r in records if r.get("type") == "sample"]
    calls = [r for r in records if r.get("type") == "call"]
    out.max_speed_joint, out.speed_ratio_percent = _latest_settings(
        list(context) + calls
    )
    kinds = {s["kind"] for s in samples}
    out.source = "samples" if samples else "getter calls"
    for s in samples:
        t = s["t"] - t0
        if s["kind"] == "joint" and (q := _numbers(s["value"])):
            out.joint_t.append(t)
            out.joint_q.append(q)
        elif s["kind"] == "cartesian" and (xyz := carpos_translation(s["value"])):
            out.cart_t.append(t)
            out.cart_xyz.append(xyz)
        elif s["kind"] == "state" and isinstance(s["value"], int):
            out.state_t.append(t)
            out.state_v.append(s["value"])
        elif s["kind"] in ("port_command", "port_feedback"):
            value = s["value"] if isinstance(s["value"], dict) else {}
            if q := _numbers(value.get("pos")):
                command = s["kind"] == "port_command"
                (out.port_cmd_t if command else out.port_fb_t).append(t)
                (out.port_cmd_q if command else out.port_fb_q).append(q)
    for c in calls:
        if c.get("code") != 0:
            continue
        t = 0.5 * (c["t_start"] + c["t_end"]) - t0
        outs = c.get("outs") or []
        if c["op"] == "getFeedbackPosJoint" and "joint" not in kinds and outs:
            if q := _numbers(outs[0]):
                out.joint_t.append(t)
                out.joint_q.append(q)
        elif c["op"] == "getFeedbackPosCartesian" and "cartesian" not in kinds and outs:
            if xyz := carpos_translation(outs[0]):
                out.cart_t.append(t)
                out.cart_xyz.append(xyz)
        elif c["op"] == "getState" and "state" not in kinds and outs:
            if isinstance(outs[0], int):
                out.state_t.append(t)
                out.state_v.append(outs[0])
    _sort(out)
    _commanded(out, calls, t0)
    return out


def _sort(out: CaseSeries) -> None:
    for t_name, v_name in (
        ("joint_t", "joint_q"),
        ("cart_t", "cart_xyz"),
        ("state_t", "state_v"),
        ("port_cmd_t", "port_cmd_q"),
        ("port_fb_t", "port_fb_q"),
    ):
        pairs = sorted(zip(getattr(out, t_name), getattr(out, v_name), strict=True))
        setattr(out, t_name, [p[0] for p in pairs])
        setattr(out, v_name, [p[1] for p in pairs])


def _before(times: list[float], values: list, t: float):
    """The last value at or before ``t``, else the first after, else None."""
    best = None
    for ti, vi in zip(times, values, strict=True):
        if ti <= t or best is None:
            best = vi
        if ti > t:
            break
    return best


def _commanded(out: CaseSeries, calls: list[dict], t0: float) -> None:
    joint_goal: list[float] | None = None
    cart_goal: list[float] | None = None
    for c in calls:
        if c.get("code") != 0 or not c.get("args"):
            continue
        op = c["op"]
        t = c["t_start"] - t0
        if op in MOTION_OPERATIONS:
            out.moved = True
        if op in JOINT_MOTION_OPERATIONS and (q := _numbers(c["args"][0])):
            if op == "movePTPJointRel":
                start = joint_goal or _before(out.joint_t, out.joint_q, t)
                if start is None or len(start) != len(q):
                    continue
                q = [a + b for a, b in zip(start, q, strict=True)]
            joint_goal = q
            out.joint_targets.append((t, q))
        elif op in _CARTESIAN_PATH_OPS:
            start = cart_goal or _before(out.cart_t, out.cart_xyz, t)
            goal = carpos_translation(c["args"][-1])
            if start is None or goal is None:
                continue
            if op == "moveCircularCartesianAbs":
                via = carpos_translation(c["args"][0])
                path = _arc(start, via, goal) if via else None
                if path:
                    out.ideal_paths.append(("ideal arc", path))
            elif op == "moveLinearCartesianAbs":
                out.ideal_paths.append(("ideal line", [start, goal]))
            cart_goal = goal
        elif op in ("movePTPCartesianRel", "moveLinearCartesianRel"):
            cart_goal = None  # the frame of a relative move is the arm's own


def _arc(p0, p1, p2) -> list[list[float]] | None:
    """Points of the circle arc from p0 through p1 to p2 (None: collinear)."""
    a, b, c = (np.asarray(p, dtype=float) for p in (p0, p1, p2))
    normal = np.cross(b - a, c - b)
    area2 = float(np.dot(normal, normal))
    if area2 < 1e-18:
        return None
    # Circumcentre of the triangle a, b, c.
    ab, ac = b - a, c - a
    centre = a + (
        np.dot(ac, ac) * np.cross(np.cross(ab, ac), ab)
        + np.dot(ab, ab) * np.cross(ac, np.cross(ab, ac))
    ) / (2.0 * area2)
    radius = float(np.linalg.norm(a - centre))
    u = (a - centre) / radius
    w = np.cross(normal / math.sqrt(area2), u)

    def angle(p):
        d = p - centre
        return math.atan2(float(np.dot(d, w)), float(np.dot(d, u))) % (2 * math.pi)

    end = angle(c) or 2 * math.pi
    thetas = np.linspace(0.0, end, ARC_POINTS)
    return [
        (centre + radius * (math.cos(t) * u + math.sin(t) * w)).tolist() for t in thetas
    ]


def _thin(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if len(t) <= MAX_POINTS_PER_LINE:
        return t, v
    step = math.ceil(len(t) / MAX_POINTS_PER_LINE)
    return t[::step], v[::step]


def windowed_speed(t: list[float], q: list[list[float]]) -> tuple[np.ndarray, ...]:
    """|dq/dt| per axis by a least-squares line over a few samples each."""
    times = np.asarray(t, dtype=float)
    values = np.asarray(q, dtype=float)
    half = SPEED_FIT_WINDOW_SAMPLES // 2
    mids, speeds = [], []
    for i in range(half, len(times) - half):
        window_t = times[i - half : i + half + 1]
        window_q = values[i - half : i + half + 1]
        centred = window_t - window_t.mean()
        denom = float(np.dot(centred, centred))
        if denom <= 0:
            continue
        slope = centred @ (window_q - window_q.mean(axis=0)) / denom
        mids.append(times[i])
        speeds.append(np.abs(slope))
    return np.asarray(mids), np.asarray(speeds)


def _panel_count(s: CaseSeries) -> list[str]:
    panels = []
    if s.joint_q and (s.moved or s.joint_targets):
        panels.append("joint")
        if (
            s.max_speed_joint
            and len(s.joint_t) >= MIN_SAMPLES_FOR_SPEED
            and len(s.max_speed_joint) == len(s.joint_q[0])
        ):
            panels.append("speed")
    if len(s.cart_xyz) >= 2 and (s.moved or s.ideal_paths):
        panels.append("cartesian")
    if len(s.state_v) >= MIN_STATE_READINGS and (s.moved or len(set(s.state_v)) > 1):
        panels.append("state")
    if s.port_fb_q or s.port_cmd_q:
        panels.append("port")
    return panels


def case_figure(case_id: str, s: CaseSeries) -> Plot | None:
    """One SVG with a panel per picture the case's series allow, or None."""
    panels = _panel_count(s)
    if not panels:
        return None
    rows = len(panels)
    plt.rcParams["svg.fonttype"] = "none"  # text stays text: small and sharp
    plt.rcParams["svg.hashsalt"] = case_id  # ids unique across inline SVGs
    fig = plt.figure(figsize=(FIGURE_WIDTH_IN, PANEL_HEIGHT_IN * rows))
    grid = fig.add_gridspec(rows, 2, hspace=0.65, wspace=0.25)
    titles = []
    for row, panel in enumerate(panels):
        if panel == "cartesian":
            _cartesian(fig.add_subplot(grid[row, 0]), s, (0, 1), "x", "y")
            _cartesian(fig.add_subplot(grid[row, 1]), s, (0, 2), "x", "z")
            titles.append("Cartesian path")
            continue
        ax = fig.add_subplot(grid[row, :])
        if panel == "joint":
            _joint(ax, s)
            titles.append("joint positions")
        elif panel == "speed":
            _speed(ax, s)
            titles.append("joint speed")
        elif panel == "port":
            _port(ax, s)
            titles.append("data ports: command against feedback")
        else:
            _state(ax, s)
            titles.append("state bits")
    buffer = io.StringIO()
    # No date in the picture: the same run draws the same page.
    fig.savefig(buffer, format="svg", metadata={"Date": None})
    plt.close(fig)
    svg = buffer.getvalue()
    svg = svg[svg.index("<svg") :]  # inline: no XML declaration or doctype
    return Plot(", ".join(titles), svg)


def _joint(ax, s: CaseSeries) -> None:
    t = np.asarray(s.joint_t)
    q = np.asarray(s.joint_q)
    # Each axis from where it began: small motions of axes far apart stay
    # visible on one scale; the start is in the legend.
    q0 = q[0]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for axis in range(q.shape[1]):
        colour = colours[axis % len(colours)]
        tt, qq = _thin(t, q[:, axis] - q0[axis])
        ax.plot(
            tt, qq, color=colour, lw=1.2, label=f"axis {axis + 1} ({q0[axis]:+.3g})"
        )
        for k, (t_cmd, goal) in enumerate(s.joint_targets):
            if axis < len(goal):
                ax.hlines(
                    goal[axis] - q0[axis],
                    t_cmd,
                    max(t[-1], t_cmd),
                    colors=colour,
                    linestyles="dashed",
                    lw=0.9,
                    label="commanded target" if axis == 0 and k == 0 else None,
                )
    ax.set_title(
        f"Joint positions from their start ({s.source}); dashed: commanded targets"
    )
    ax.set_xlabel("time since the case began (s)")
    ax.set_ylabel("change (rad or m)")
    ax.legend(fontsize=7, ncol=4, loc="best")
    ax.grid(alpha=0.3)


def _speed(ax, s: CaseSeries) -> None:
    mids, speeds = windowed_speed(s.joint_t, s.joint_q)
    if len(mids):
        limits = np.asarray(s.max_speed_joint, dtype=float)
        share = speeds / np.where(limits > 0, limits, np.inf) * PERCENT
        for axis in range(share.shape[1]):
            tt, vv = _thin(mids, share[:, axis])
            ax.plot(tt, vv, lw=1.1, label=f"axis {axis + 1}")
    if s.speed_ratio_percent is not None:
        ax.axhline(
            s.speed_ratio_percent,
            color="crimson",
            ls="--",
            lw=1.2,
            label=f"speed ratio {s.speed_ratio_percent:g} %",
        )
    ax.set_title("Joint speed as a share of each axis's maximum speed")
    ax.set_xlabel("time since the case began (s)")
    ax.set_ylabel("% of max speed")
    ax.legend(fontsize=7, ncol=4, loc="best")
    ax.grid(alpha=0.3)


def _cartesian(ax, s: CaseSeries, dims: tuple[int, int], xl: str, yl: str) -> None:
    xyz = np.asarray(s.cart_xyz)
    ax.plot(xyz[:, dims[0]], xyz[:, dims[1]], lw=1.4, label="measured path")
    ax.plot(xyz[0, dims[0]], xyz[0, dims[1]], "o", ms=4, color="green", label="start")
    for label, path in s.ideal_paths:
        p = np.asarray(path)
        ax.plot(p[:, dims[0]], p[:, dims[1]], "--", color="crimson", lw=1, label=label)
    ax.set_title(f"Cartesian path, {xl}{yl} plane")
    ax.set_xlabel(f"{xl} (m)")
    ax.set_ylabel(f"{yl} (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)


def _state(ax, s: CaseSeries) -> None:
    t = np.asarray(s.state_t)
    values = np.asarray(s.state_v, dtype=np.int64)
    names = list(STATE_BITS)
    for row, name in enumerate(names):
        bit = (values & STATE_BITS[name]) > 0
        ax.step(t, row + 0.8 * bit, where="post", lw=1.3)
    ax.set_yticks([row + 0.4 for row in range(len(names))])
    ax.set_yticklabels(
        [f"{name} 0x{STATE_BITS[name]:02x}" for name in names], fontsize=7
    )
    ax.set_ylim(-0.3, len(names))
    ax.set_title("State bits over time (raised: 1)")
    ax.set_xlabel("time since the case began (s)")
    ax.grid(alpha=0.3, axis="x")


def _port(ax, s: CaseSeries) -> None:
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    axes = max(len(q) for q in s.port_fb_q + s.port_cmd_q)
    for axis in range(axes):
        colour = colours[axis % len(colours)]
        for times, values, style, what in (
            (s.port_fb_t, s.port_fb_q, "-", "feedback"),
            (s.port_cmd_t, s.port_cmd_q, "--", "command"),
        ):
            pairs = [
                (t, q[axis])
                for t, q in zip(times, values, strict=True)
                if axis < len(q)
            ]
            if not pairs:
                continue
            tt, vv = _thin(
                np.asarray([p[0] for p in pairs]), np.asarray([p[1] for p in pairs])
            )
            ax.plot(
                tt,
                vv,
                style,
                color=colour,
                lw=1.2 if style == "-" else 0.9,
                label=f"axis {axis + 1} {what}",
            )
    ax.set_title("Data ports: commanded positions (dashed) against feedback")
    ax.set_xlabel("time since the case began (s; when the suite sent or got it)")
    ax.set_ylabel("position (rad or m)")
    ax.legend(fontsize=7, ncol=4, loc="best")
    ax.grid(alpha=0.3)
