"""Which pictures show a rule's evidence, and what a case's picture is.

Kept apart from :mod:`conformance.report.plots` (which draws, with
matplotlib) so that report.html can be laid out, and the drawn figures passed
around, without importing matplotlib.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# The panels, in the order they are stacked; those against time share it.
JOINT, SPEED, GRIPPER, STATE, PORT, CARTESIAN = (
    "joint",
    "speed",
    "gripper",
    "state",
    "port",
    "cartesian",
)
PANEL_ORDER = (JOINT, SPEED, GRIPPER, STATE, PORT, CARTESIAN)

# The calls before a case that say which speed limits were in force in it
# (the speed panel's scale): the only records a figure needs from before it.
SETTINGS_OPERATIONS = ("getMaxSpeedJoint", "setMaxSpeedJoint", "setSpeedJoint")

# Where each rule's evidence is seen, by rule id or by a prefix ending in ".";
# the longest match wins. () for rules judged on replies alone (return codes,
# values read back): their evidence is the table of calls, not a picture.
RULE_PANELS: dict[str, tuple[str, ...]] = {
    "RET.": (),
    "STATE.": (STATE,),
    "STATE.MOVING": (STATE, JOINT),
    "COMMON.ALARM.": (STATE,),
    "COMMON.ALARM.3": (STATE, JOINT),
    "COMMON.FB.": (JOINT,),
    "COMMON.FB.2": (JOINT, STATE),
    "COMMON.INFO.": (),
    "COMMON.LIMIT.": (),
    "COMMON.LIMIT.4": (JOINT,),
    "COMMON.LIMIT.5": (STATE, JOINT),
    "COMMON.SERVO.": (STATE,),
    "COMMON.SERVO.1": (STATE, JOINT),
    "COMMON.SERVO.3": (STATE, JOINT),
    "MID.PTP.J.": (JOINT,),
    "MID.PTP.C.": (CARTESIAN, JOINT),
    "MID.LIN.": (CARTESIAN,),
    "MID.CIRC.": (CARTESIAN,),
    "MID.AXES.": (CARTESIAN,),
    "MID.AXES.7": (CARTESIAN, JOINT),
    "MID.HOME.": (),
    "MID.HOME.3": (JOINT,),
    "MID.GRIP.": (GRIPPER,),
    "MID.MOVE.": (JOINT,),
    "MID.MOVE.1": (STATE, JOINT),
    "MID.MOVE.2": (STATE, JOINT),
    "MID.MOVE.3": (STATE,),
    "MID.MOVE.4": (STATE, JOINT),
    "MID.MOVE.6": (CARTESIAN,),
    "MID.MOVE.7": (JOINT, CARTESIAN),
    "MID.FLOW.": (STATE, JOINT),
    "MID.SPEED.": (),
    "MID.SPEED.2": (SPEED, JOINT),
    "MID.SPEED.3": (SPEED, JOINT),
    "MID.SPEED.4": (CARTESIAN,),
    "MID.ACCEL.": (),
    "MID.ACCEL.3": (SPEED, JOINT),
    "MID.LIMIT.": (),
    "MID.FRAME.": (CARTESIAN,),
    "MID.FB.": (CARTESIAN,),
    "PORT.": (PORT,),
}


@dataclass
class Plot:
    """A case's picture: ``svg`` ("" when nothing could be drawn) and, for
    each panel a rule asked for that the case's records cannot show, why."""

    title: str
    svg: str
    notes: list[str] = field(default_factory=list)


def rule_panels(rule_id: str) -> tuple[str, ...]:
    """The panels that show ``rule_id``'s evidence (the longest match in
    ``RULE_PANELS``); () for a rule judged on replies alone or not listed."""
    best, length = (), -1
    for key, panels in RULE_PANELS.items():
        matches = rule_id == key or (key.endswith(".") and rule_id.startswith(key))
        if matches and len(key) > length:
            best, length = panels, len(key)
    return best
