"""The pictures of report.html: what a case saw, as inline SVG.

For one case, from its records (calls and samples, the ``to_json`` forms):

- joint positions against time, with each commanded joint target dashed;
- joint speed as a share of each axis's maximum, against the speed ratio set;
- the gripper axis of the feedback against the gripper commands;
- the state bits over time;
- for a servo-level arm's data ports, each axis's commanded position (dashed)
  against its feedback over time;
- the Cartesian path (two projections) against the ideal line or arc.

Which panels a case gets: those its data show (a motion, a state that
changed) and, for a case that did not pass a rule, the panels that hold that
rule's evidence (``RULE_PANELS``): a state-bit rule gets the state bits even
when no bit ever changed, a gripper rule the gripper. The panels against time
share their time axis.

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
from matplotlib.figure import Figure  # noqa: E402

from conformance.report.mcap_trace import carpos_translation  # noqa: E402
from conformance.report.panels import (  # noqa: E402
    CARTESIAN,
    GRIPPER,
    JOINT,
    PANEL_ORDER,
    PORT,
    SETTINGS_OPERATIONS,
    SPEED,
    STATE,
    Plot,
    rule_panels,
)
from conformance.spec.vocabulary import (  # noqa: E402
    GRIPPER_CLOSED_PERCENT,
    GRIPPER_OPERATIONS,
    JOINT_MOTION_OPERATIONS,
    MOTION_OPERATIONS,
    RATIO_MAX_PERCENT,
    STATE_BITS,
)

FIGURE_WIDTH_IN = 9.0
PANEL_HEIGHT_IN = 2.4
MAX_POINTS_PER_LINE = 600  # more are thinned: the picture stays light
MARKED_POINTS = 30  # a line of this many points or fewer shows each reading
SPEED_FIT_WINDOW_SAMPLES = 5  # samples in each display fit of a speed
MIN_SAMPLES_FOR_SPEED = SPEED_FIT_WINDOW_SAMPLES + 2
MIN_STATE_READINGS = 3
ARC_POINTS = 120
PERCENT = 100.0
LEGEND_FONT = 7
# The figure's margins (in): y labels and bit names left, legends right.
LEFT_MARGIN_IN = 1.25
RIGHT_MARGIN_IN = 1.65
TOP_MARGIN_IN = 0.3
BOTTOM_MARGIN_IN = 0.5
PANEL_GAP_IN = 0.8  # between stacked panels: a title and the time labels
TIME_LABEL = "time since the case began (s)"

_CARTESIAN_PATH_OPS = (
    "moveLinearCartesianAbs",
    "moveCircularCartesianAbs",
    "movePTPCartesianAbs",
)
_CARTESIAN_RELATIVE_OPS = (
    "moveLinearCartesianRel",
    "moveCircularCartesianRel",
    "movePTPCartesianRel",
)
_NO_DATA = {
    JOINT: "getFeedbackPosJoint was never read",
    SPEED: "too few joint samples, or no maximum speeds read, to draw speeds",
    GRIPPER: "the feedback has no gripper axis (ManipInfo isGripper false)",
    STATE: "getState was never read",
    PORT: "nothing was sent or received on the data ports",
    CARTESIAN: "getFeedbackPosCartesian was never read",
}
_NOTE_NAMES = {
    JOINT: "joint positions",
    SPEED: "joint speeds",
    GRIPPER: "gripper axis",
    STATE: "state bits",
    PORT: "data-port values",
    CARTESIAN: "Cartesian path",
}
_PANEL_TITLES = {
    JOINT: "joint positions",
    SPEED: "joint speed",
    GRIPPER: "gripper",
    STATE: "state bits",
    PORT: "data ports: command against feedback",
    CARTESIAN: "Cartesian path",
}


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
    # The index of the gripper axis in the joint feedback (spec: the arm axes
    # J1..Jn, then the gripper where ManipInfo says isGripper), else None.
    gripper_axis: int | None = None
    # Each gripper command: when, its ratio (0 % closed, 100 % open), its name.
    gripper_commands: list[tuple[float, float, str]] = field(default_factory=list)
    t_end: float = 0.0  # the case's last record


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
        if (
            rec.get("type") != "call"
            or rec.get("code") != 0
            or rec["op"] not in SETTINGS_OPERATIONS
        ):
            continue
        if rec["op"] == "getMaxSpeedJoint" and rec.get("outs"):
            max_speed = _numbers(rec["outs"][0]) or max_speed
        elif rec["op"] == "setMaxSpeedJoint" and rec.get("args"):
            max_speed = _numbers(rec["args"][0]) or max_speed
        elif rec["op"] == "setSpeedJoint" and rec.get("args"):
            if isinstance(rec["args"][0], (int, float)):
                ratio = float(rec["args"][0])
    return max_speed, ratio


def gripper_axis_of(manip_info: dict | None) -> int | None:
    """Where the gripper is in the joint feedback: after the arm's axes."""
    if not isinstance(manip_info, dict) or not manip_info.get("isGripper"):
        return None
    axes = manip_info.get("axisNum")
    return axes if isinstance(axes, int) and axes >= 0 else None


def series_of(
    records: list[dict], context: list[dict] = (), manip_info: dict | None = None
) -> CaseSeries:
    """The series of one case's ``records``; ``context`` are the run's records
    before the case (where the speed limits in force were read or set);
    ``manip_info`` says which feedback axis is the gripper."""
    out = CaseSeries(gripper_axis=gripper_axis_of(manip_info))
    if not records:
        return out
    t0 = min(r.get("t_start", r.get("t", math.inf)) for r in records)
    out.t_end = max(r.get("t_end", r.get("t", t0)) for r in records) - t0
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
    _one_length(out)
    _commanded(out, calls, t0)
    return out


def _one_length(out: CaseSeries) -> None:
    """Keep the joint readings of the length most read: an arm whose
    feedback changes length (a COMMON.FB.1 failure) still plots."""
    lengths = [len(q) for q in out.joint_q]
    if len(set(lengths)) <= 1:
        return
    common = max(set(lengths), key=lengths.count)
    pairs = [(t, q) for t, q in zip(out.joint_t, out.joint_q, strict=True)]
    out.joint_t = [t for t, q in pairs if len(q) == common]
    out.joint_q = [q for t, q in pairs if len(q) == common]


def _sort(out: CaseSeries) -> None:
    for t_name, v_name in (
        ("joint_t", "joint_q"),
        ("cart_t", "cart_xyz"),
        ("state_t", "state_v"),
        ("port_cmd_t", "port_cmd_q"),
        ("port_fb_t", "port_fb_q"),
    ):
        pairs = sorted(
            zip(getattr(out, t_name), getattr(out, v_name), strict=True),
            key=lambda p: p[0],
        )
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


def _offset(start: list[float], delta: list[float] | None) -> list[float] | None:
    """A relative Cartesian argument's position: the spec's Ruling adds the
    translation in the robot frame (spec 3.1, MID.PTP.C.2)."""
    if delta is None:
        return None
    return [a + b for a, b in zip(start, delta, strict=True)]


def _gripper_ratio(op: str, args: list) -> float | None:
    if op == "openGripper":
        return float(RATIO_MAX_PERCENT)
    if op == "closeGripper":
        return float(GRIPPER_CLOSED_PERCENT)
    if args and isinstance(args[0], (int, float)) and not isinstance(args[0], bool):
        return float(args[0])
    return None


def _commanded(out: CaseSeries, calls: list[dict], t0: float) -> None:
    """The targets and ideal paths of the case's accepted motion commands."""
    joint_goal: list[float] | None = None
    cart_goal: list[float] | None = None
    for c in calls:
        if c.get("code") != 0:
            continue
        op = c["op"]
        args = c.get("args") or []
        t = c["t_start"] - t0
        if op not in MOTION_OPERATIONS:
            continue
        out.moved = True
        if op in GRIPPER_OPERATIONS:
            ratio = _gripper_ratio(op, args)
            if ratio is not None:
                out.gripper_commands.append((t, ratio, op))
            continue  # the arm's axes and its pose stay where they were
        if op in JOINT_MOTION_OPERATIONS and (q := _numbers(args[0] if args else None)):
            if op == "movePTPJointRel":
                start = joint_goal or _before(out.joint_t, out.joint_q, t)
                if start is None or len(start) < len(q):
                    joint_goal = None
                    continue
                q = [a + b for a, b in zip(start[: len(q)], q, strict=True)]
            joint_goal = q
            out.joint_targets.append((t, q))
            cart_goal = None
            continue
        joint_goal = None  # a Cartesian motion or goHome: joints end elsewhere
        if op not in _CARTESIAN_PATH_OPS + _CARTESIAN_RELATIVE_OPS or not args:
            cart_goal = None
            continue
        start = cart_goal or _before(out.cart_t, out.cart_xyz, t)
        goal = carpos_translation(args[-1])
        via = carpos_translation(args[0]) if len(args) > 1 else None
        if start is not None and op in _CARTESIAN_RELATIVE_OPS:
            goal, via = _offset(start, goal), _offset(start, via)
        if start is None or goal is None:
            cart_goal = None
            continue
        if op.startswith("moveCircular"):
            path = _arc(start, via, goal) if via else None
            if path:
                out.ideal_paths.append(("ideal arc", path))
        elif op.startswith("moveLinear"):
            out.ideal_paths.append(("ideal line", [start, goal]))
        cart_goal = goal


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


# -- which panels ----------------------------------------------------------------


def _axis_count(s: CaseSeries) -> int:
    return len(s.joint_q[0]) if s.joint_q else 0


def _arm_axes(s: CaseSeries) -> int:
    """The arm's axes in the joint feedback (the gripper axis left out)."""
    n = _axis_count(s)
    return s.gripper_axis if s.gripper_axis is not None and s.gripper_axis < n else n


def _speed_axes(s: CaseSeries) -> int:
    """How many axes have a maximum speed to compare with (0: none)."""
    if not s.max_speed_joint or len(s.joint_t) < MIN_SAMPLES_FOR_SPEED:
        return 0
    if len(s.max_speed_joint) in (_axis_count(s), _arm_axes(s)):
        return len(s.max_speed_joint)
    return 0


def _has_data(s: CaseSeries, panel: str) -> bool:
    """Whether the series can draw ``panel`` at all (a flat series can)."""
    if panel == JOINT:
        return bool(s.joint_q)
    if panel == SPEED:
        return _speed_axes(s) > 0
    if panel == GRIPPER:
        return (
            s.gripper_axis is not None
            and bool(s.joint_q)
            and s.gripper_axis < _axis_count(s)
        )
    if panel == STATE:
        return bool(s.state_v)
    if panel == PORT:
        return bool(s.port_fb_q or s.port_cmd_q)
    return bool(s.cart_xyz)


def _shown_anyway(s: CaseSeries, panel: str) -> bool:
    """Whether the data alone make the panel worth drawing (a motion)."""
    if panel == JOINT:
        return s.moved or bool(s.joint_targets)
    if panel == SPEED:
        return s.moved and JOINT in _shown(s)
    if panel == GRIPPER:
        return bool(s.gripper_commands)
    if panel == STATE:
        return len(s.state_v) >= MIN_STATE_READINGS and (
            s.moved or len(set(s.state_v)) > 1
        )
    if panel == PORT:
        return True
    return len(s.cart_xyz) >= 2 and (s.moved or bool(s.ideal_paths))


def _shown(s: CaseSeries) -> set[str]:
    return {
        p
        for p in (JOINT, GRIPPER, STATE, PORT, CARTESIAN)
        if _has_data(s, p) and _shown_anyway(s, p)
    }


def choose_panels(
    s: CaseSeries, rules: tuple[str, ...] | list[str] = ()
) -> tuple[list[str], list[str]]:
    """The panels of a case's picture, in stacking order, and a note for each
    panel one of ``rules`` (those the case did not pass) asks for but the
    case's records cannot show."""
    wanted = {p for rule in rules for p in rule_panels(rule)}
    chosen = set(_shown(s))
    if SPEED not in wanted and _has_data(s, SPEED) and _shown_anyway(s, SPEED):
        chosen.add(SPEED)
    notes = []
    for panel in PANEL_ORDER:
        if panel not in wanted:
            continue
        if _has_data(s, panel):
            chosen.add(panel)
        else:
            notes.append(f"no {_NOTE_NAMES[panel]} to plot: {_NO_DATA[panel]}")
    return [p for p in PANEL_ORDER if p in chosen], notes


# -- drawing ---------------------------------------------------------------------


def build_figure(
    case_id: str, s: CaseSeries, rules: tuple[str, ...] | list[str] = ()
) -> tuple[Figure | None, list[str], list[str]]:
    """The case's figure (None when no panel can be drawn), the titles of its
    panels and the notes of ``choose_panels``. The caller closes the figure."""
    panels, notes = choose_panels(s, rules)
    if not panels:
        return None, [], notes
    heights = [1.6 if p == CARTESIAN else (1.25 if p == STATE else 1.0) for p in panels]
    plt.rcParams["svg.fonttype"] = "none"  # text stays text: small and sharp
    plt.rcParams["svg.hashsalt"] = case_id  # ids unique across inline SVGs
    height_in = PANEL_HEIGHT_IN * sum(heights)
    fig = plt.figure(figsize=(FIGURE_WIDTH_IN, height_in))
    # Fixed margins (a layout engine costs a second a figure): the y labels
    # on the left, the legends right of the axes, where they cover nothing.
    grid = fig.add_gridspec(
        len(panels),
        2,
        height_ratios=heights,
        left=LEFT_MARGIN_IN / FIGURE_WIDTH_IN,
        right=1.0 - RIGHT_MARGIN_IN / FIGURE_WIDTH_IN,
        top=1.0 - TOP_MARGIN_IN / height_in,
        bottom=BOTTOM_MARGIN_IN / height_in,
        hspace=_hspace(height_in, len(panels)),
        wspace=0.3,
    )
    titles = []
    time_axes = []
    for row, panel in enumerate(panels):
        titles.append(_PANEL_TITLES[panel])
        if panel == CARTESIAN:
            _cartesian(fig.add_subplot(grid[row, 0]), s, (0, 1), "x", "y", False)
            _cartesian(fig.add_subplot(grid[row, 1]), s, (0, 2), "x", "z", True)
            continue
        share = time_axes[0] if time_axes else None
        ax = fig.add_subplot(grid[row, :], sharex=share)
        time_axes.append(ax)
        {
            JOINT: _joint,
            SPEED: _speed,
            GRIPPER: _gripper,
            STATE: _state,
            PORT: _port,
        }[panel](ax, s)
    for ax in time_axes:
        ax.set_xlabel(TIME_LABEL)
    if time_axes and s.t_end > 0:
        left, right = time_axes[0].get_xlim()
        time_axes[0].set_xlim(min(left, 0.0), max(right, s.t_end))
    return fig, titles, notes


def _hspace(height_in: float, rows: int) -> float:
    """The gap between stacked panels as a share of a panel's mean height."""
    usable = height_in - TOP_MARGIN_IN - BOTTOM_MARGIN_IN
    panel = (usable - (rows - 1) * PANEL_GAP_IN) / rows
    return PANEL_GAP_IN / panel


def case_figure(
    case_id: str, s: CaseSeries, rules: tuple[str, ...] | list[str] = ()
) -> Plot | None:
    """One SVG with a panel per picture the case's series and ``rules`` (the
    rules it did not pass) call for; None when there is nothing to show."""
    fig, titles, notes = build_figure(case_id, s, rules)
    if fig is None:
        return Plot("", "", notes) if notes else None
    buffer = io.StringIO()
    # No date in the picture: the same run draws the same page.
    fig.savefig(buffer, format="svg", metadata={"Date": None})
    plt.close(fig)
    svg = buffer.getvalue()
    svg = svg[svg.index("<svg") :]  # inline: no XML declaration or doctype
    return Plot(", ".join(titles), svg, notes)


def _axis_label(s: CaseSeries, axis: int) -> str:
    return "gripper" if axis == s.gripper_axis else f"J{axis + 1}"


def _legend_outside(ax, title: str | None = None, columns: int = 1) -> None:
    """The legend right of the axes, where it covers no curve."""
    handles, _labels = ax.get_legend_handles_labels()
    if not handles:
        return
    legend = ax.legend(
        fontsize=LEGEND_FONT,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
        ncol=columns,
        title=title,
        title_fontsize=LEGEND_FONT,
        frameon=False,
    )
    legend.get_title().set_multialignment("left")


def _line(ax, t, v, **style) -> None:
    """A line, with a marker on each reading when there are few of them."""
    if len(t) <= MARKED_POINTS:
        style.setdefault("marker", "o")
        style.setdefault("ms", 3)
    ax.plot(t, v, **style)


def _joint(ax, s: CaseSeries) -> None:
    t = np.asarray(s.joint_t)
    q = np.asarray(s.joint_q)
    # Each axis from where it began: small motions of axes far apart stay
    # visible on one scale; the start is in the legend.
    q0 = q[0]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for axis in range(q.shape[1]):
        tt, qq = _thin(t, q[:, axis] - q0[axis])
        label = f"{_axis_label(s, axis)} {q0[axis]:+.3g}"
        _line(ax, tt, qq, color=colours[axis % len(colours)], lw=1.2, label=label)
    for k, (t_cmd, goal) in enumerate(s.joint_targets):
        for axis in range(min(len(goal), q.shape[1])):
            ax.hlines(
                goal[axis] - q0[axis],
                t_cmd,
                max(t[-1], t_cmd),
                colors=colours[axis % len(colours)],
                linestyles="dashed",
                lw=0.9,
                label="commanded\ntarget (dashed)" if axis == 0 and k == 0 else None,
            )
    ax.set_title(
        f"Joint positions from their start ({s.source}); dashed: commanded targets",
        fontsize=10,
    )
    ax.set_ylabel("change since the\nstart (rad or m)")
    _legend_outside(ax, "axis, its position\nat the start (rad or m)")
    ax.grid(alpha=0.3)


def _speed(ax, s: CaseSeries) -> None:
    axes = _speed_axes(s)
    mids, speeds = windowed_speed(s.joint_t, [q[:axes] for q in s.joint_q])
    if len(mids):
        limits = np.asarray(s.max_speed_joint[:axes], dtype=float)
        share = speeds / np.where(limits > 0, limits, np.inf) * PERCENT
        for axis in range(share.shape[1]):
            tt, vv = _thin(mids, share[:, axis])
            ax.plot(tt, vv, lw=1.1, label=_axis_label(s, axis))
    if s.speed_ratio_percent is not None:
        ax.axhline(
            s.speed_ratio_percent,
            color="crimson",
            ls="--",
            lw=1.2,
            label=f"speed ratio set\n{s.speed_ratio_percent:g} %",
        )
    ax.set_title("Joint speed as a share of each axis's maximum speed", fontsize=10)
    ax.set_ylabel("% of the axis's\nmaximum speed")
    _legend_outside(ax, "axis")
    ax.grid(alpha=0.3)


def _gripper(ax, s: CaseSeries) -> None:
    axis = s.gripper_axis
    pairs = [(t, q[axis]) for t, q in zip(s.joint_t, s.joint_q, strict=True)]
    tt, vv = _thin(np.asarray([p[0] for p in pairs]), np.asarray([p[1] for p in pairs]))
    _line(ax, tt, vv, color="tab:brown", lw=1.4, label="gripper axis\n(feedback)")
    styles = ("-", "--", "-.", ":")
    for k, (t_cmd, ratio, op) in enumerate(s.gripper_commands):
        ax.axvline(
            t_cmd,
            color="dimgrey",
            ls=styles[k % len(styles)],
            lw=1.0,
            label=f"{op} ({ratio:g} %)\nsent at {t_cmd:.3g} s",
        )
    ax.set_title(
        "Gripper: its axis in the joint feedback against the gripper commands "
        f"({GRIPPER_CLOSED_PERCENT} % closed, {RATIO_MAX_PERCENT} % open)",
        fontsize=10,
    )
    ax.set_ylabel("gripper position\n(rad or m)")
    _legend_outside(ax, "grey lines: a command")
    ax.grid(alpha=0.3)


# The height of a raised bit in the state panel (a row is 1 high).
BIT_HIGH = 0.7


def _state(ax, s: CaseSeries) -> None:
    t = list(s.state_t)
    values = list(s.state_v)
    if s.t_end > t[-1]:  # the last reading holds until the case ended
        t.append(s.t_end)
        values.append(values[-1])
    # A step line needs only the readings where the state changed (and the
    # last): thousands of equal readings draw the same picture from two.
    keep = [
        i
        for i in range(len(values))
        if i in (0, len(values) - 1) or values[i] != values[i - 1]
    ]
    times = np.asarray([t[i] for i in keep])
    bits = np.asarray([values[i] for i in keep], dtype=np.int64)
    names = list(STATE_BITS)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    marked = len(s.state_t) <= MARKED_POINTS
    for row, name in enumerate(names):
        colour = colours[row % len(colours)]
        level = row + BIT_HIGH * ((bits & STATE_BITS[name]) > 0)
        ax.step(times, level, where="post", lw=1.3, color=colour)
        ax.fill_between(times, row, level, step="post", color=colour, alpha=0.2)
        if marked:
            read = np.asarray(s.state_v, dtype=np.int64) & STATE_BITS[name]
            ax.plot(s.state_t, row + BIT_HIGH * (read > 0), "o", ms=3, color=colour)
    ax.set_yticks([row + BIT_HIGH / 2 for row in range(len(names))])
    ax.set_yticklabels(
        [f"{name} 0x{STATE_BITS[name]:02x}" for name in names], fontsize=LEGEND_FONT
    )
    ax.tick_params(axis="y", length=0)
    ax.set_ylim(-0.3, len(names))
    # The two levels of each row, on the right: what "up" means.
    levels = ax.secondary_yaxis("right")
    levels.set_yticks(
        [row + h for row in range(len(names)) for h in (0.0, BIT_HIGH)],
        ["0", "1"] * len(names),
        fontsize=LEGEND_FONT - 1,
    )
    levels.set_ylabel("bit value (1: raised)", fontsize=LEGEND_FONT)
    ax.set_title(
        f"State bits read by getState ({len(s.state_t)} readings): a row is up "
        "and shaded while its bit reads 1",
        fontsize=10,
    )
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
                label=f"{_axis_label(s, axis)} {what}",
            )
    ax.set_title(
        "Data ports: commanded positions (dashed) against feedback (when the "
        "suite sent or got them)",
        fontsize=10,
    )
    ax.set_ylabel("position\n(rad or m)")
    _legend_outside(ax, columns=2 if axes > 4 else 1)
    ax.grid(alpha=0.3)


def _cartesian(
    ax, s: CaseSeries, dims: tuple[int, int], xl: str, yl: str, legend: bool
) -> None:
    xyz = np.asarray(s.cart_xyz)
    _line(ax, xyz[:, dims[0]], xyz[:, dims[1]], lw=1.4, label="measured path")
    ax.plot(xyz[0, dims[0]], xyz[0, dims[1]], "o", ms=5, color="green", label="start")
    ax.plot(xyz[-1, dims[0]], xyz[-1, dims[1]], "s", ms=4, color="black", label="end")
    for label, path in s.ideal_paths:
        p = np.asarray(path)
        ax.plot(p[:, dims[0]], p[:, dims[1]], "--", color="crimson", lw=1, label=label)
    ax.set_title(f"Cartesian path, {xl}{yl} plane (tool position)", fontsize=10)
    ax.set_xlabel(f"{xl} (m)")
    ax.set_ylabel(f"{yl} (m)")
    ax.set_aspect("equal", adjustable="datalim")
    if legend:
        handles, labels = ax.get_legend_handles_labels()
        unique = dict(zip(labels, handles, strict=True))
        ax.legend(
            unique.values(),
            unique.keys(),
            fontsize=LEGEND_FONT,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            borderaxespad=0.0,
            frameon=False,
        )
    ax.grid(alpha=0.3)
