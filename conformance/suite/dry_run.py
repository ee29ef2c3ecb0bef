"""What ``jara-conform run --dry-run`` prints: the motions, and where they stay.

Nothing is connected to and nothing moves. For each case the run would keep,
it names the motion commands the case's rules are about, whether its values
are generated (Hypothesis, drawn inside the envelope) or fixed, and whether it
would run against this target (cases marked ``invalid_motion`` need
``--allow-invalid-motions`` against an arm that is not the bundled reference).
Then the envelope every motion is checked against by the client itself
(``conformance/link/envelope.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

from conformance.link.envelope import MAX_CARTESIAN_STEP_M, MAX_CARTESIAN_TURN_RAD
from conformance.spec.profile import Profile
from conformance.spec.vocabulary import MOTION_OPERATIONS

# What a case does besides motion commands that also moves or stops the arm.
_ARM_STATE_OPERATIONS = ("servoOFF", "stop", "pause", "resume")


@dataclass(frozen=True)
class PlannedCase:
    """One case the run would keep, as collection sees it."""

    case_id: str
    rule_ids: tuple[str, ...]
    generated: bool
    invalid_motion: str | None  # the marker's reason, None when unmarked
    source: str = ""  # the case function's source text
    # The marker's where_needed: the case runs either way, and sends them
    # only where they are allowed and it has no valid arguments.
    invalid_where_needed: bool = False


def motion_operations(source: str) -> list[str]:
    """The motion commands a case's own code names, in the spec's order.

    Read from the case's source: an operation named in quotes, or every
    motion command where the case loops over them.
    """
    if "MOTION_OPERATIONS" in source:
        return list(MOTION_OPERATIONS + _ARM_STATE_OPERATIONS)
    return [
        op
        for op in MOTION_OPERATIONS + _ARM_STATE_OPERATIONS
        if f'"{op}"' in source or f"'{op}'" in source
    ]


def case_source(function) -> str:
    """The source of a case function and of the module-level helpers it calls
    by name in the same file (one level), so that motions sent through a
    helper are listed too."""
    import inspect

    try:
        text = inspect.getsource(function)
    except (OSError, TypeError):
        return ""
    module = inspect.getmodule(function)
    extra = []
    for name, value in vars(module).items() if module else ():
        if (
            inspect.isfunction(value)
            and value is not function
            and f"{name}(" in text
            and getattr(value, "__module__", None) == module.__name__
        ):
            try:
                extra.append(inspect.getsource(value))
            except (OSError, TypeError):
                pass
    return "\n".join([text, *extra])


def envelope_lines(profile: Profile) -> list[str]:
    env = profile.envelope
    if env.joint_box is None:
        joints = "the arm's joint soft limits as it reports them at the start"
    else:
        boxes = ", ".join(f"[{lo:.4g}, {hi:.4g}]" for lo, hi in env.joint_box)
        joints = f"[{boxes}] (rad or m), narrowed to the arm's soft limits"
    if env.workspace_box is None:
        work = "none given: no Cartesian bound is known"
    else:
        work = ", ".join(
            f"{axis} [{lo:.4g}, {hi:.4g}]"
            for axis, (lo, hi) in zip("xyz", env.workspace_box, strict=True)
        )
    return [
        f"envelope (profile {profile.name}):",
        f"  joint box: {joints}",
        f"  workspace box (m, robot frame): {work}",
        f"  speed ratio cap: {env.speed_ratio_cap_percent} % (never set higher); "
        "no maximum speed above the arm's own at the start",
        f"  generated joint targets: at most {env.max_step_rad} rad (or m) from "
        "the start pose, inside the joint box",
        f"  Cartesian targets and paths: within {MAX_CARTESIAN_STEP_M} m and "
        f"{MAX_CARTESIAN_TURN_RAD} rad of a pose read at rest at joints inside "
        "the box (PTP Cartesian paths are not bounded by the arm's kinematics: "
        "they are kept to such small steps)",
    ]


def plan_lines(
    cases: list[PlannedCase],
    profile: Profile,
    bundled_reference: bool,
    allow_invalid: bool,
) -> list[str]:
    """Every line ``--dry-run`` prints."""
    lines = ["dry run: nothing is connected to and nothing moves", ""]
    lines.append("cases and the motions they command:")
    moving = 0
    for case in cases:
        ops = motion_operations(case.source)
        kind = "generated" if case.generated else "fixed"
        what = ", ".join(ops) if ops else "no motion command"
        if case.invalid_motion is not None and case.invalid_where_needed:
            runs = f"  [sends {case.invalid_motion}" + (
                " where it has no valid arguments]"
                if bundled_reference or allow_invalid
                else ": not here, without --allow-invalid-motions]"
            )
        elif case.invalid_motion is not None and not (
            bundled_reference or allow_invalid
        ):
            runs = (
                f"  [not run: sends {case.invalid_motion}; needs "
                "--allow-invalid-motions]"
            )
        elif case.invalid_motion is not None:
            runs = f"  [sends {case.invalid_motion}]"
        else:
            runs = ""
        if ops:
            moving += 1
        lines.append(f"  {case.case_id} ({kind}): {what}{runs}")
    lines.append("")
    lines.append(
        f"{len(cases)} cases, {moving} of them command motions; every case also "
        "brings the arm back to its start pose (PTP joint) before it runs"
    )
    lines.append("")
    lines += envelope_lines(profile)
    if not bundled_reference:
        lines.append("")
        lines.append("a real arm: the run asks before the first motion (or give --yes)")
    return lines
