"""Spec section 4: a servo-level component's data ports (PORT.*).

The cases reach the component's TimedJointPos ports through connectors
(``conformance.openrtm.data_ports``): the feedback port is read for the whole case,
commands go out from a sender thread at the component's cmdCycle. A target
without data ports makes every rule here ``not_applicable``.

Times come from the component's own stamps where the rule is about its
timing (PORT.FB.1, PORT.CMD.3); bounds on following are cycles of cmdCycle
times ``--timeout-scale`` plus the link's round trip and the reader's poll.
The sender measures its own lateness: a stream it could not keep at the
cycle is an ``error`` of the case, never the arm's failure. PORT.CMD.3 needs
the axes' maximum speeds, which only the arm's URDF (``--urdf``) gives a
servo-level component (it has no getMaxSpeedJoint).
"""

from __future__ import annotations

import contextlib
import math
import statistics
import time

import pytest

from conformance.cases._helpers import joints_of, limit_seq, limits, read
from conformance.openrtm.data_ports import (
    PULL_POLL_SHARE,
    PortSession,
    SendReport,
    ramp,
)
from conformance.spec.tolerances import (
    PORT_FOLLOW_CYCLES,
    PORT_HOLD_CYCLES,
    PORT_LIMIT_MARGIN_RAD,
    PORT_OBSERVE_SAMPLES,
    PORT_OVERSPEED_FACTOR,
    PORT_PERIOD_TOLERANCE,
    PORT_RAMP_SHARE_OF_MAX,
    PORT_RAMP_SPEED_RAD_S,
    PORT_RAMP_STEP_RAD,
    PORT_SENDER_LATE_CYCLES,
    PORT_SENDER_LATE_SHARE,
    PORT_SPEED_TOLERANCE,
    PORT_SPEED_WINDOW_CYCLES,
    PORT_STILL_RAD,
    POSE_REACHED_RAD,
)
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import (
    ALARM_JOINT_SOFT_LIMIT,
    ALARM_OVERSPEED,
    OK,
    STATE_ALARM,
)
from conformance.suite.checks import CaseError, CheckFailed, RuleOutcome


class ServoCase:
    """One case's view of the servo level: ports, timing, limits, speeds."""

    def __init__(self, ports: PortSession, arm, common, session_, manip_info) -> None:
        self.ports = ports
        self.arm = arm
        self.common = common
        self.cycle_s = ports.cycle_s
        self.scale = session_.timing.scale
        self.axis_num = int(manip_info["axisNum"])
        self.width = self.axis_num + (1 if manip_info["isGripper"] else 0)
        self.noise = session_.profile.feedback_noise
        link = session_.link
        rtt = link.rtt_p95_s if link is not None else 0.0
        self.latency_s = rtt + self.cycle_s * PULL_POLL_SHARE
        self.max_speed = _urdf_speeds(session_, self.axis_num)
        slowest = min(self.max_speed) if self.max_speed else None
        self.ramp_speed = (
            PORT_RAMP_SHARE_OF_MAX * slowest
            if slowest is not None
            else PORT_RAMP_SPEED_RAD_S
        )
        self.envelope_step = session_.profile.envelope.max_step_rad
        self.start: list[float] = []

    # -- times ------------------------------------------------------------
    def cycles_s(self, cycles: float) -> float:
        return cycles * self.cycle_s * self.scale

    @property
    def follow_s(self) -> float:
        """How long after a command the feedback must show it (PORT.CMD.1)."""
        return self.cycles_s(PORT_FOLLOW_CYCLES) + self.latency_s

    def produced(self, samples) -> list[tuple[float, tuple[float, ...]]]:
        """(when each sample was taken, on the suite's clock; its values).

        The component's stamps are mapped to the suite's clock by the least
        delay seen (receive time minus stamp): a reader held up by the
        machine's load then never makes a prompt arm look late.
        """
        offset = min(s.t_recv - s.sample.t_s for s in samples)
        return [(s.sample.t_s + offset, s.sample.pos) for s in samples]

    def samples_after(self, t: float) -> list:
        """Every feedback sample so far, once one taken after ``t`` (suite
        clock) has arrived, or after the settle time."""
        limit = time.monotonic() + self.arm.timing.settle_s
        while True:
            samples = self.ports.feedback.samples()
            decoded = [s for s in samples if s.sample is not None]
            if len(decoded) != len(samples) or time.monotonic() > limit:
                return samples
            if decoded and max(t_ for t_, _ in self.produced(decoded)) > t:
                return samples
            time.sleep(self.cycle_s)

    # -- positions --------------------------------------------------------
    def here(self) -> list[float]:
        """The newest feedback of the port (all axes), else of the getter."""
        latest = self.ports.latest(self.follow_s)
        if latest is not None and len(latest.sample.pos) == self.width:
            return list(latest.sample.pos)
        return [float(x) for x in self.arm.joints()]

    def with_arm(self, arm_q: list[float], base: list[float]) -> list[float]:
        """``arm_q`` for the arm axes, ``base`` for the gripper."""
        return list(arm_q[: self.axis_num]) + list(base[self.axis_num :])

    def stream(self, goal: list[float], hold_cycles: int = PORT_HOLD_CYCLES):
        """Ramp from here to ``goal`` at the ramp speed, then hold it."""
        start = self.here()
        positions = ramp(start, goal, self.ramp_speed, self.cycle_s)
        positions += [list(goal)] * hold_cycles
        return self.ports.commands.send(positions)

    def go_to(self, goal: list[float]) -> None:
        """Bring the arm to ``goal`` through the command port, or raise."""
        if max(abs(a - b) for a, b in zip(self.here(), goal, strict=True)) <= (
            POSE_REACHED_RAD
        ):
            return
        report = self.stream(goal)
        here = self.here()
        if max(abs(a - b) for a, b in zip(here, goal, strict=True)) > POSE_REACHED_RAD:
            raise AssertionError(
                f"the arm did not come back to its start pose through the command "
                f"port: at {here}, sent {goal} ({report.describe()})"
            )


def _urdf_speeds(session_, axis_num: int) -> list[float] | None:
    """Maximum joint speeds of the arm axes from ``--urdf``, if given."""
    path = session_.options.urdf
    if path is None:
        return None
    import pinocchio as pin  # lazy: needed only with --urdf, and slow to import

    model = pin.buildModelFromUrdf(str(path))
    # The arm axes are the first movable joints in tree order (urdf_model.py).
    movable = [j for j in range(1, model.njoints) if model.joints[j].nv == 1]
    speeds = [float(model.velocityLimit[model.joints[j].idx_v]) for j in movable]
    speeds = speeds[:axis_num]
    if len(speeds) < axis_num or not all(math.isfinite(v) and v > 0 for v in speeds):
        return None
    return speeds


@pytest.fixture
def servo(ports, arm, common, session_, manip_info):
    """The servo level at its start pose, put back there after the case."""
    case = ServoCase(ports, arm, common, session_, manip_info)
    start = [float(x) for x in arm.baseline.start_joint]
    case.start = start
    case.go_to(start)
    yield case
    arm.reset()  # alarms cleared, servo on, soft limits back
    case.go_to(start)


@contextlib.contextmanager
def _judged_on(
    judge, rule: str, case: ServoCase, report: SendReport, timed: bool = True
):
    """Judge the arm on a stream of the suite's sender. With ``timed`` (the
    check depends on the commands' timing), a failure found while the sender
    itself was off its period (late sends, missed slots) is the suite's
    ``error``, not the arm's ``fail``: the arm is never blamed for the suite's
    lateness. Commands the component refused, or a link that broke, are
    judged first."""
    try:
        broken = [c for c in report.failed() if c.status.startswith("CORBA.")]
        if broken:
            judge.error(rule, f"put on the command port raised {broken[0].status}")
        refused = report.failed()
        _require(
            judge,
            rule,
            not refused,
            "put() of commands sent at the component's own cycle",
            "PORT_OK",
            f"{refused[0].status} ({len(refused)} of {len(report.sent)} commands)"
            if refused
            else "",
        )
        yield
    except CheckFailed as exc:
        late = report.late_share(case.cycles_s(PORT_SENDER_LATE_CYCLES))
        if timed and late > PORT_SENDER_LATE_SHARE:
            raise CaseError(
                rule,
                f"{exc.message}\n  but the suite's own sender did not keep the "
                f"{case.cycle_s * 1e3:g} ms cycle ({late:.0%} of its sends late; "
                f"{report.describe()}), so the arm is not judged on this stream: "
                "rerun on a less loaded machine",
            ) from None
        raise


def _require(judge, rule: str, condition: bool, what: str, expected, actual) -> None:
    """Stop with a failure unless ``condition``, without passing the rule
    yet (the case records its pass, with what it measured, at the end)."""
    if not condition:
        judge.fail(rule, what, str(expected), str(actual))


def _passed_with(judge, rule: str, message: str) -> None:
    """Pass ``rule`` with what was measured (the getters' own checks may
    have passed it already, without a message)."""
    current = judge.outcomes.get(rule)
    if current is None or current.verdict == Verdict.PASS:
        judge.outcomes[rule] = RuleOutcome(Verdict.PASS, message)


def _decoded(judge, rule: str, samples) -> list:
    bad = [s for s in samples if s.sample is None]
    if bad:
        judge.fail(rule, "feedback port data", "CDR of a TimedJointPos", bad[0].problem)
    return samples


def _alarm_codes(judge, rule: str, common) -> list[int]:
    return [int(a.code) for a in read(judge, rule, common, "getActiveAlarm")]


def _wait_alarm(case: ServoCase, judge, rule: str, code: int) -> list[int]:
    limit = time.monotonic() + case.arm.timing.state_lag_s + case.follow_s
    while True:
        codes = _alarm_codes(judge, rule, case.common)
        if code in codes or time.monotonic() > limit:
            return codes
        time.sleep(case.cycle_s)


# -- PORT.FB.1 -----------------------------------------------------------------------


@pytest.mark.rules("PORT.FB.1")
def test_feedback_stream(servo, judge):
    rule = "PORT.FB.1"
    since = time.monotonic()
    samples = servo.ports.feedback.wait_for(
        PORT_OBSERVE_SAMPLES + 1,
        since,
        servo.cycles_s(PORT_OBSERVE_SAMPLES * 3) + servo.latency_s,
    )
    if servo.ports.feedback.failure:
        judge.error(rule, servo.ports.feedback.failure)
    judge.check(
        rule,
        len(samples) > PORT_OBSERVE_SAMPLES,
        f"feedback samples within {PORT_OBSERVE_SAMPLES * 3} cycles (x scale)",
        f"more than {PORT_OBSERVE_SAMPLES}",
        f"{len(samples)}",
    )
    values = [s.sample for s in _decoded(judge, rule, samples)]
    for v in values:
        judge.check(
            rule,
            len(v.pos) == servo.width,
            "values per feedback sample",
            f"{servo.width} (axisNum {servo.axis_num}"
            + (" + gripper)" if servo.width > servo.axis_num else ")"),
            f"{len(v.pos)}",
        )
        judge.check(rule, v.finite, "feedback values", "finite", f"{list(v.pos)}")
        judge.check(rule, v.time_valid, "feedback stamp nsec", "< 1e9", f"{v.nsec}")
    periods = [b.t_s - a.t_s for a, b in zip(values, values[1:], strict=False)]
    for k, period in enumerate(periods):
        judge.check(
            rule,
            period > 0,
            f"stamps of feedback samples {k + 1} and {k + 2}",
            "strictly increasing",
            f"{values[k].t_s:.6f} s then {values[k + 1].t_s:.6f} s",
        )
    median = statistics.median(periods)
    judge.check(
        rule,
        abs(median - servo.cycle_s) <= PORT_PERIOD_TOLERANCE * servo.cycle_s,
        f"median period of {len(periods)} feedback stamps",
        f"cmdCycle {servo.cycle_s * 1e3:g} ms within {PORT_PERIOD_TOLERANCE:.0%}",
        f"{median * 1e3:.3f} ms",
    )


# -- PORT.FB.2 -----------------------------------------------------------------------


@pytest.mark.rules("PORT.FB.2")
def test_feedback_agrees_with_getter(servo, judge, common):
    rule = "PORT.FB.2"
    goal = servo.with_arm(servo.arm.step_target(PORT_RAMP_STEP_RAD), servo.start)
    positions = ramp(servo.here(), goal, servo.ramp_speed, servo.cycle_s)
    stream = servo.ports.commands.start(positions + [goal] * PORT_HOLD_CYCLES)
    readings = []
    while stream.running:
        t0 = time.monotonic()
        q = joints_of(judge, rule, common)
        readings.append((t0, time.monotonic(), q))
        time.sleep(2 * servo.cycle_s)  # pacing only: the sender needs the GIL
    report = stream.join()
    with _judged_on(judge, rule, servo, report):
        # Wait for the samples taken after the last reading (the reader may
        # lag behind on a loaded machine; that is no fault of the arm).
        samples = servo.samples_after(readings[-1][1] + servo.cycles_s(1) * 2)
        samples = _decoded(judge, rule, samples)
        # One cycle of motion at the commanded speed, and the feedback's noise.
        tolerance = (
            servo.ramp_speed * servo.cycle_s + 2 * servo.noise + POSE_REACHED_RAD
        )
        window = servo.cycles_s(1) + servo.latency_s
        taken = servo.produced(samples)
        for t0, t1, q in readings:
            near = [pos for t, pos in taken if t0 - window <= t <= t1 + window]
            if not near:
                judge.error(rule, "no feedback sample arrived around a getter call")
            for axis in range(min(len(q), len(near[0]))):
                lo = min(p[axis] for p in near) - tolerance
                hi = max(p[axis] for p in near) + tolerance
                _require(
                    judge,
                    rule,
                    lo <= q[axis] <= hi,
                    f"getFeedbackPosJoint axis {axis + 1} against the port's samples "
                    f"of the same moment (+-{window * 1e3:.1f} ms)",
                    f"within [{lo:.6f}, {hi:.6f}]",
                    f"{q[axis]:.6f}",
                )
        _passed_with(
            judge,
            rule,
            f"{len(readings)} getter readings during a ramp agree; {report.describe()}",
        )


# -- PORT.CMD.1 ----------------------------------------------------------------------


@pytest.mark.rules("PORT.CMD.1")
def test_commands_are_followed(servo, judge):
    rule = "PORT.CMD.1"
    goal = servo.with_arm(servo.arm.step_target(PORT_RAMP_STEP_RAD), servo.start)
    start = servo.here()
    positions = ramp(start, goal, servo.ramp_speed, servo.cycle_s)
    report = servo.ports.commands.send(positions + [goal] * PORT_HOLD_CYCLES)
    with _judged_on(judge, rule, servo, report):
        time.sleep(servo.follow_s)
        samples = _decoded(judge, rule, servo.ports.feedback.samples())
        step = servo.ramp_speed * servo.cycle_s
        tolerance = step + POSE_REACHED_RAD
        taken = servo.produced(samples)
        for sent in report.sent:
            due = sent.t_sent + servo.follow_s
            reached = any(
                sent.t_sent <= t <= due
                and max(abs(a - b) for a, b in zip(pos, sent.pos, strict=False))
                <= tolerance
                for t, pos in taken
            )
            if not reached:
                after = [pos for t, pos in taken if t >= sent.t_sent]
                judge.fail(
                    rule,
                    f"command {sent.slot + 1} of {len(positions)} ({list(sent.pos)})",
                    f"feedback within {tolerance:.4g} of it within "
                    f"{servo.follow_s * 1e3:.0f} ms",
                    f"feedback then: {list(after[0]) if after else 'none'}",
                )
        _passed_with(
            judge,
            rule,
            f"{len(report.sent)} commands followed within "
            f"{servo.follow_s * 1e3:.0f} ms; {report.describe()}",
        )


# -- PORT.CMD.2 ----------------------------------------------------------------------


@pytest.mark.rules("PORT.CMD.2")
def test_command_outside_soft_limits(servo, judge, common, jara):
    rule = "PORT.CMD.2"
    original = limits(read(judge, rule, common, "getSoftLimitJoint"))
    here = servo.here()
    lo, hi = original[0]
    if here[0] + 2 * PORT_LIMIT_MARGIN_RAD <= hi:
        sign, bound = 1.0, here[0] + PORT_LIMIT_MARGIN_RAD
        narrowed = [(lo, bound)] + original[1:]
    elif here[0] - 2 * PORT_LIMIT_MARGIN_RAD >= lo:
        sign, bound = -1.0, here[0] - PORT_LIMIT_MARGIN_RAD
        narrowed = [(bound, hi)] + original[1:]
    else:
        judge.not_applicable(rule, "J1 stands too near both of its soft limits")
    reply = common.call("setSoftLimitJoint", limit_seq(jara, narrowed))
    if reply.code != OK:
        judge.not_applicable(
            rule, f"setSoftLimitJoint answered {reply.code}: no narrower limit to test"
        )
    goal = list(here)
    goal[0] = here[0] + sign * 2 * PORT_LIMIT_MARGIN_RAD
    report = servo.stream(goal)
    with _judged_on(judge, rule, servo, report, timed=False):
        time.sleep(servo.follow_s)
        samples = _decoded(judge, rule, servo.ports.feedback.samples())
        beyond = [
            s.sample.pos[0] for s in samples if sign * (s.sample.pos[0] - bound) > 0
        ]
        worst = max((sign * (v - bound) for v in beyond), default=0.0)
        judge.check(
            rule,
            worst <= POSE_REACHED_RAD,
            f"J1 while commanded to {goal[0]:.4f}, past its soft limit {bound:.4f}",
            f"not past the limit (by more than {POSE_REACHED_RAD:g})",
            f"{worst:.4g} past it",
        )
        codes = _wait_alarm(servo, judge, rule, ALARM_JOINT_SOFT_LIMIT)
        judge.check(
            rule,
            ALARM_JOINT_SOFT_LIMIT in codes,
            "getActiveAlarm after a command outside the joint soft limits",
            "alarm 0x00000004",
            ", ".join(f"0x{c:08x}" for c in codes) or "no alarm",
        )


# -- PORT.CMD.3 ----------------------------------------------------------------------


@pytest.mark.rules("PORT.CMD.3")
def test_overspeed_step(servo, judge, common):
    rule = "PORT.CMD.3"
    if servo.max_speed is None:
        judge.not_applicable(
            rule,
            "the axes' maximum speeds are unknown (a servo-level component has no "
            "getMaxSpeedJoint): give the arm's URDF with --urdf",
        )
    v_max = servo.max_speed[0]
    step = PORT_OVERSPEED_FACTOR * v_max * servo.cycle_s
    soft = limits(read(judge, rule, common, "getSoftLimitJoint"))[0]
    here = servo.here()
    room_up, room_down = soft[1] - here[0], here[0] - soft[0]
    sign = 1.0 if room_up >= room_down else -1.0
    if step > min(max(room_up, room_down), servo.envelope_step):
        judge.not_applicable(
            rule,
            f"a step of {step:.3g} rad on J1 ({PORT_OVERSPEED_FACTOR:g} cycles at "
            "its maximum speed) leaves its soft limits or the envelope",
        )
    goal = list(here)
    goal[0] += sign * step
    hold = math.ceil(PORT_OVERSPEED_FACTOR) + PORT_HOLD_CYCLES
    since = time.monotonic()
    report = servo.ports.commands.send([goal] * hold)
    with _judged_on(judge, rule, servo, report, timed=False):
        time.sleep(servo.follow_s)
        samples = _decoded(judge, rule, servo.ports.feedback.samples(since))
        values = [s.sample for s in samples]
        lag = PORT_SPEED_WINDOW_CYCLES
        for a, b in zip(values, values[lag:], strict=False):
            dt = b.t_s - a.t_s
            if dt <= 0:
                continue  # stamps are PORT.FB.1's to judge
            speed = abs(b.pos[0] - a.pos[0]) / dt
            allowed = v_max * (1 + PORT_SPEED_TOLERANCE) + 2 * servo.noise / dt
            judge.check(
                rule,
                speed <= allowed,
                f"J1 speed over {lag} cycles of the component's stamps after a step "
                f"of {step:.4g} rad",
                f"at most its maximum {v_max:g} (+{PORT_SPEED_TOLERANCE:.0%})",
                f"{speed:.4g}",
            )
        codes = _alarm_codes(judge, rule, common)
        reached = bool(values) and abs(values[-1].pos[0] - goal[0]) <= POSE_REACHED_RAD
        judge.check(
            rule,
            ALARM_OVERSPEED in codes or reached,
            "a step needing more than the maximum speed",
            "refused with alarm 0x00000003, or followed at the limited speed",
            f"no alarm 0x3 (alarms: {codes or 'none'}), and J1 at "
            f"{values[-1].pos[0] if values else 'unknown'} for {goal[0]:.4f}",
        )


# -- PORT.CMD.4 ----------------------------------------------------------------------


def _still(judge, rule: str, servo: ServoCase, since: float, what: str) -> None:
    samples = _decoded(judge, rule, servo.ports.feedback.samples(since))
    if not samples:
        judge.error(rule, "no feedback sample arrived while the commands went out")
    first = samples[0].sample.pos
    moved = max(
        abs(a - b) for s in samples for a, b in zip(s.sample.pos, first, strict=False)
    )
    judge.check(
        rule,
        moved <= PORT_STILL_RAD + 2 * servo.noise,
        what,
        f"the feedback stays put (within {PORT_STILL_RAD:g})",
        f"it moved {moved:.4g}",
    )


@pytest.mark.rules("PORT.CMD.4")
def test_servo_off_commands_not_followed(servo, judge, common):
    rule = "PORT.CMD.4"
    judge.expect_code(rule, common.call("servoOFF"), OK, "servoOFF")
    here = servo.here()
    goal = servo.with_arm(servo.arm.step_target(PORT_RAMP_STEP_RAD), here)
    since = time.monotonic()
    report = servo.stream(goal)
    with _judged_on(judge, rule, servo, report, timed=False):
        time.sleep(servo.follow_s)
        _still(judge, rule, servo, since, "commands sent with the servo off")
        # Back on, the arm must not catch up with what it was sent while off.
        judge.expect_code(rule, common.call("servoON"), OK, "servoON")
        since = time.monotonic()
        time.sleep(servo.follow_s + servo.cycles_s(PORT_FOLLOW_CYCLES))
        _still(judge, rule, servo, since, "after servoON, the commands sent while off")


@pytest.mark.rules("PORT.CMD.4")
def test_alarm_commands_not_followed(servo, judge, common, jara):
    rule = "PORT.CMD.4"
    original = limits(read(judge, rule, common, "getSoftLimitJoint"))
    here = servo.here()
    lo, hi = original[0]
    if here[0] + 2 * PORT_LIMIT_MARGIN_RAD > hi:
        judge.not_applicable(rule, "J1 stands too near its upper soft limit")
    bound = here[0] + PORT_LIMIT_MARGIN_RAD
    narrowed = [(lo, bound)] + original[1:]
    reply = common.call("setSoftLimitJoint", limit_seq(jara, narrowed))
    if reply.code != OK:
        judge.not_applicable(rule, f"setSoftLimitJoint answered {reply.code}")
    outside = list(here)
    outside[0] = bound + PORT_LIMIT_MARGIN_RAD
    servo.ports.commands.send([outside] * PORT_FOLLOW_CYCLES)
    codes = _wait_alarm(servo, judge, rule, ALARM_JOINT_SOFT_LIMIT)
    state = int(read(judge, rule, common, "getState"))
    if not codes and not state & STATE_ALARM:
        judge.not_applicable(
            rule,
            "no alarm could be provoked through the command port (a command "
            "outside the soft limits raised none: see PORT.CMD.2)",
        )
    stopped = servo.here()
    inside = list(stopped)
    inside[0] = stopped[0] - PORT_LIMIT_MARGIN_RAD
    since = time.monotonic()
    report = servo.stream(inside)
    with _judged_on(judge, rule, servo, report, timed=False):
        time.sleep(servo.follow_s)
        _still(judge, rule, servo, since, "commands sent with an alarm active")
