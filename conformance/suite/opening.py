"""Opening the target for a run: its objects, ManipInfo (or what stands in for
it), the baseline settings, the timing, the data ports, the link's measure,
and who presses the emergency stop (:func:`open_arm`,
:func:`choose_emergency_stop`). The plugin calls these at the session's start;
what cannot be done stops the run with :class:`ArmSetupError`, said once."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from conformance.link.client import ArmClient
from conformance.link.envelope import MAX_CARTESIAN_PATH_M, MAX_CARTESIAN_TURN_RAD
from conformance.link.orb import client_orb
from conformance.link.target import open_target
from conformance.link.urdf_model import UrdfError, UrdfModel
from conformance.openrtm.data_ports import DataPortError, DataPorts, describe_port
from conformance.spec.tolerances import Timing, motion_time_s
from conformance.suite import console
from conformance.suite.arm_state import ArmState, ArmStateError
from conformance.suite.axes_guess import AxesGuess, guess_axes
from conformance.suite.cartesian_fit import BoxFit
from conformance.suite.checks import CaseError, describe_reply
from conformance.suite.emergency_stop import OperatorStop, SignalledStop
from conformance.suite.link_timing import measure_link
from conformance.suite.preconditions import AXES, Blocker
from conformance.suite.sampling import pose_matrix
from conformance.suite.session import Session


class ArmSetupError(Exception):
    """The run cannot start on this target (said once; no case runs)."""


def choose_emergency_stop(run: Session, reference_pid: int | None) -> None:
    """Who presses the emergency stop for the cases that need one: the run
    itself for the bundled reference it started (by the reference's signals),
    else the person at the arm with --operator, else nobody (those cases are
    then skipped: "needs --operator")."""
    if run.options.bundled_reference and reference_pid is not None:
        try:
            run.arm.emergency_stop = SignalledStop.of_child(reference_pid)
        except ArmStateError as exc:
            raise ArmSetupError(f"--jara-reference-pid: {exc}") from exc
    elif run.options.operator:
        run.arm.emergency_stop = OperatorStop(console.ask)


def open_arm(run: Session) -> None:
    import jara_idl

    jara, _ = jara_idl.load()
    options = run.options
    run.recorder.case_id = "run:start"
    target = open_target(options.common_ref, options.middle_ref, run.deadline_s)
    run.target = target
    run.common = ArmClient(target.common, "common", run.recorder, run.deadline_s)
    if target.middle is not None:
        run.middle = ArmClient(target.middle, "middle", run.recorder, run.deadline_s)
    reply = run.common.call("getManipInfo")
    info, unreadable = read_manip_info(reply)
    run.manip_info = info
    cycle_ms = info["cmdCycle"] if info is not None else None
    cycle_s = (
        max(1, cycle_ms) * run.profile.cmd_cycle_unit_s
        if cycle_ms is not None
        else STAND_IN_CMD_CYCLE_S
    )
    run.timing = Timing(cmd_cycle_s=cycle_s, scale=options.timeout_scale)
    run.arm = ArmState(
        jara,
        run.common,
        run.middle,
        info["axisNum"] if info is not None else 0,
        run.timing,
        speed_ratio_percent=run.profile.envelope.speed_ratio_cap_percent,
        optional_operations=run.optional_operations(),
        feedback_noise=run.profile.feedback_noise,
    )
    try:
        base = run.arm.read_baseline()
    except ArmStateError as exc:
        raise ArmSetupError(f"could not read the arm's settings: {exc}") from exc
    run.timing = timing_for_motions(run, base)
    run.arm.timing = run.timing
    run.arm.box_fit = box_fit_for(run, base)
    if info is not None and info["axisNum"] < 1:
        unreadable = f"getManipInfo answered axisNum {info['axisNum']}"
    if unreadable:
        guess_manip_info(run, base, unreadable)
    run.jara = jara
    open_data_ports(run)
    measure_the_link(run)
    run.recorder.case_id = None


def timing_for_motions(run, base) -> Timing:
    """The run's timing with the longest motion the suite commands on this
    arm, at the speed ratio cap and the longer of the minimum acceleration
    times (the one in effect cannot be read; the suite's cases set it where
    they depend on it): two of the envelope's largest joint steps at the
    slowest axis's reported maximum speed, or the longest Cartesian path and
    turn the envelope lets through at the reported maximum Cartesian speeds
    (drawn arm 54: 0.08 m/s, whose linear motion outlasted a watch sized by
    its joints), whichever is longer. Unchanged where no speed is known."""
    envelope = run.profile.envelope
    ratio = envelope.speed_ratio_cap_percent
    accel = max(base.min_accel_time_joint or 0.0, base.min_accel_time_cartesian or 0.0)
    motions = []
    speeds = base.max_speed_joint
    if speeds and min(speeds) > 0:
        motions.append(motion_time_s(2.0 * envelope.max_step_rad, speeds, ratio, accel))
    if base.max_speed_cartesian and min(base.max_speed_cartesian) > 0:
        translation, rotation = base.max_speed_cartesian
        motions.append(motion_time_s(MAX_CARTESIAN_PATH_M, [translation], ratio, accel))
        motions.append(motion_time_s(MAX_CARTESIAN_TURN_RAD, [rotation], ratio, accel))
    if not motions:
        return run.timing
    return replace(run.timing, motion_s=max(motions))


def box_fit_for(run: Session, base) -> BoxFit | None:
    """What keeps the suite's joint steps inside the arm's Cartesian
    soft-limit box (:mod:`conformance.suite.cartesian_fit`): only with
    ``--urdf``, and where the box, the start's joints and its Cartesian
    feedback could be read (else None: the steps as sized, and an arm that
    stops at its box blocks the cases with that named cause)."""
    if run.options.urdf is None or run.middle is None:
        return None
    axes = run.arm.axis_num
    if axes < 1 or not base.soft_limit_cartesian or len(base.start_joint) < axes:
        return None
    reply = run.middle.call("getFeedbackPosCartesian")
    if reply.code != 0:
        return None
    try:
        pose = pose_matrix(reply.value.carPos)
        model = UrdfModel(run.options.urdf, axes)
        return BoxFit(
            model.fk,
            base.base_offset if base.base_offset is not None else np.eye(4)[:3],
            base.start_joint[:axes],
            pose,
            base.soft_limit_cartesian,
        )
    except (UrdfError, AttributeError, TypeError, ValueError, LookupError):
        # A malformed pose (MID.FB.1's to judge) or a URDF the run's checks
        # let through but that does not fit the arm: no fit, steps as sized.
        return None
    except np.linalg.LinAlgError:
        return None  # a singular base offset or pose: no frame to predict in


# The command cycle (s) the run's timing assumes when getManipInfo cannot say:
# long for a controller, so that what rests on it is judged leniently.
STAND_IN_CMD_CYCLE_S = 0.02


def read_manip_info(reply) -> tuple[dict | None, str]:
    """The run's ManipInfo from getManipInfo's reply, or None and why it
    cannot be used (not OK, a malformed reply: RET.1 and COMMON.INFO.1 judge
    the reply itself; the run goes on without it)."""
    if reply.code != 0:
        return None, f"getManipInfo answered {describe_reply(reply)}"
    try:
        info = reply.value
        return {
            "manufactur": str(info.manufactur),
            "type": str(info.type),
            "axisNum": int(info.axisNum),
            "cmdCycle": int(info.cmdCycle),
            "isGripper": bool(info.isGripper),
        }, ""
    except (AttributeError, TypeError, ValueError, LookupError) as exc:
        return None, f"getManipInfo answered a malformed ManipInfo ({exc})"


def guess_manip_info(run: Session, base, unreadable: str) -> None:
    """Without a usable ManipInfo: the axes from the profile or the
    feedback's length (else the cases that need them are blocked, see the
    ``manip_info`` fixture and ArmState.reset), the timing on
    STAND_IN_CMD_CYCLE_S if it was not read at all; said once."""
    box = run.profile.envelope.joint_box
    guess = guess_axes(
        len(base.start_joint),
        len(base.soft_limit_joint),
        len(box) if box is not None else None,
    )
    if isinstance(guess, AxesGuess):
        run.arm.axis_num = guess.axis_num
        run.arm.axes_guess = guess
        axes = (
            f"{guess.axis_num} axes{' and a gripper' if guess.is_gripper else ''} "
            f"taken from {guess.source}"
        )
    else:
        run.arm.axes_blocker = Blocker(
            AXES, "getManipInfo", unreadable.removeprefix("getManipInfo answered ")
        )
        axes = f"the cases that need the axis count are blocked ({guess})"
    if run.manip_info is None:
        axes += f"; timing assumes a {STAND_IN_CMD_CYCLE_S * 1000:.0f} ms command cycle"
    console.line(f"jara-conform: warning: {unreadable}: {axes}", err=True)


def open_data_ports(run: Session) -> None:
    """Describe the data ports given (conformance/openrtm/data_ports.py); a target
    without them keeps the reason, which makes their rules not applicable."""
    import omniORB
    from omniORB import CORBA

    options = run.options
    if not (options.command_port_ref and options.feedback_port_ref):
        run.data_ports_absent = options.no_data_ports_reason or (
            "no data ports were given: they are reached through a servo-level "
            "RT component (--naming HOST:PORT --rtc PATH)"
        )
        return
    try:
        from rtctree.rtc import RTC

        refs = [
            client_orb().string_to_object(ior)._narrow(RTC.PortService)
            for ior in (options.command_port_ref, options.feedback_port_ref)
        ]
        for ref in refs:
            omniORB.setClientCallTimeout(ref, max(1, round(run.deadline_s * 1000)))
        run.data_ports = DataPorts(*(describe_port(ref) for ref in refs))
    except (DataPortError, CORBA.Exception, AttributeError) as exc:
        run.data_ports_error = f"the data ports cannot be reached: {exc}"


def measure_the_link(run: Session) -> None:
    """Round trips and sampling jitter, which widen every timing tolerance."""

    run.recorder.case_id = "run:link"
    try:
        run.link = measure_link(run.common, run.middle, run.timing)
    except CaseError as exc:
        raise ArmSetupError(f"measuring the link: {exc.message}") from exc
