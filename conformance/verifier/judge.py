"""The traffic judge: :class:`Verifier`, made of one mixin per rule family.

The suite drives an arm; the verifier only watches calls that someone else
made (live, through ``jara-conform proxy``, or offline, from any trace the
suite or the proxy wrote) and judges every reply by what the traffic itself
proves (the state model of :mod:`.model`). It is fed call by call, in the
order the calls ended, each as the ``CallRecord.to_json()`` dict, with the
operations still in flight when it ended (:meth:`Verifier.feed`). Live and
offline feeds are the same data, so a saved trace gives the same verdicts as
the live run.

Each call goes to the families that judge its kind: every reply to the
return codes (:mod:`.codes`); getState to the state bits (:mod:`.state_bits`),
getActiveAlarm to the alarms (:mod:`.alarms`), the other getters to their
values (:mod:`.getters`) and the read-back (:mod:`.readback`); a command's
arguments to :mod:`.arguments`, then motions to :mod:`.motion`, servo and
flow commands to :mod:`.servo` and :mod:`.flow`, setters to :mod:`.setters`;
readings at rest also to the gripper (:mod:`.gripper`) and the frames
(:mod:`.frames`); and every call to the client's view (:mod:`.client`).
:data:`JUDGED_RULES` is what the families declare.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence

from conformance.spec.rules import load_catalogue
from conformance.spec.verdicts import Verdict
from conformance.spec.vocabulary import FLOW_OPERATIONS, FRAME_OPERATIONS, GETTERS, OK
from conformance.verifier.alarms import AlarmRules
from conformance.verifier.arguments import ArgumentRules
from conformance.verifier.client import ClientView
from conformance.verifier.codes import ReturnCodeRules
from conformance.verifier.findings import Finding, Violation, settle
from conformance.verifier.flow import FlowRules
from conformance.verifier.frames import FrameRules
from conformance.verifier.getters import GetterRules
from conformance.verifier.gripper import GripperRules
from conformance.verifier.model import MOTIONS, SETTINGS, Obs
from conformance.verifier.motion import MotionRules
from conformance.verifier.readback import ReadbackRules
from conformance.verifier.servo import ServoRules
from conformance.verifier.setters import SetterRules
from conformance.verifier.state_bits import StateBitRules

# How many violations of one rule a report lists one by one (the rest counted).
MAX_LISTED_PER_RULE = 50
NOT_EXERCISED = "not exercised: the traffic held no call that tests it"
NOT_JUDGEABLE = (
    "not judged from traffic: it needs the arm observed in motion or an alarm "
    "provoked, which only the suite does (jara-conform run)"
)
_GETTERS = frozenset(GETTERS)


class Verifier(
    ReturnCodeRules,
    StateBitRules,
    AlarmRules,
    GetterRules,
    ReadbackRules,
    ArgumentRules,
    MotionRules,
    ServoRules,
    FlowRules,
    GripperRules,
    FrameRules,
    SetterRules,
    ClientView,
):
    """Judge the traffic, one call at a time (see the module docstring).

    ``Verifier(manip_info, level, timeout_scale, feedback_noise)``, as
    :class:`~.model.Model` says: ``manip_info`` (dict of ManipInfo fields)
    is what the arm said at the start, when known; a getManipInfo in the
    traffic also teaches it. ``level`` is "strict" or "lenient";
    ``timeout_scale`` the global factor time tolerances are scaled by;
    ``feedback_noise`` the profile's noise (COMMON.FB.2).
    """

    # -- the public side --------------------------------------------------------------
    def feed(self, call: dict, in_flight: Sequence[str] = ()) -> list[Finding]:
        """Judge one call (``CallRecord.to_json()``), fed in the order calls
        ended; ``in_flight`` names the operations still running when it ended.
        Returns what it found (violations and client findings)."""
        self._found = []
        try:
            obs = Obs(
                int(call.get("seq") or 0),
                str(call["op"]),
                float(call["t_start"]),
                float(call["t_end"]),
            )
        except (KeyError, TypeError, ValueError):
            self.unreadable += 1
            return []
        self.calls += 1
        self._in_flight = tuple(in_flight)
        self._client_before(obs, call)
        self._judge_reply_code(obs, call)
        code = call.get("code")
        if isinstance(code, int) and not isinstance(code, bool):
            self._judge(obs, code, call.get("args") or [], call.get("outs") or [])
        if obs.op in FRAME_OPERATIONS:
            self._frame_calls += 1
        self._register_cause(obs, code if isinstance(code, int) else None)
        self._client_after(obs, code if isinstance(code, int) else None, call)
        return self._found

    @property
    def exercised(self) -> list[str]:
        settle(self.tallies)
        return [r for r, t in self.tallies.items() if t.verdict is not Verdict.SKIPPED]

    def violations(self) -> list[Violation]:
        """The violations that count (those set aside by :func:`settle` not)."""
        settle(self.tallies)
        return [v for t in self.tallies.values() for v in t.counted]

    def rule_entries(self, catalogue_ids: Iterable[str]) -> list[dict]:
        """One entry per rule id (report.json's ``rules``, without the
        catalogue's text): verdict, cases (each violation, and one for the
        passes), and why a rule was not judged."""
        settle(self.tallies)
        entries = []
        for rule_id in catalogue_ids:
            tally = self.tallies.get(rule_id)
            if tally is None or tally.verdict is Verdict.SKIPPED:
                reason = NOT_EXERCISED if tally is not None else NOT_JUDGEABLE
                if tally is not None and tally.set_aside:
                    reason = _set_aside_text(tally)
                entries.append(
                    {
                        "id": rule_id,
                        "verdict": "skipped",
                        "cases": [],
                        "message": reason,
                    }
                )
                continue
            counted = tally.counted
            cases = [
                {
                    "id": f"call #{v.seq} {v.op}",
                    "verdict": v.verdict.value,
                    "message": v.message(),
                    "duration_s": round(v.duration_s, 6),
                    "operations": [v.op],
                }
                for v in counted[:MAX_LISTED_PER_RULE]
            ]
            entry: dict = {"id": rule_id, "verdict": tally.verdict.value}
            if len(counted) > MAX_LISTED_PER_RULE:
                entry["message"] = (
                    f"{len(counted)} violations; the first "
                    f"{MAX_LISTED_PER_RULE} are listed"
                )
            if tally.set_aside:
                entry["message"] = " ".join(
                    filter(None, [entry.get("message"), _set_aside_text(tally)])
                )
            if tally.passes:
                cases.append(
                    {
                        "id": "traffic",
                        "verdict": "pass",
                        "message": f"{tally.passes} replies judged without violation",
                        "duration_s": 0.0,
                        "operations": [],
                    }
                )
            entry["cases"] = cases
            entries.append(entry)
        return entries

    # -- which families judge a call -------------------------------------------------
    def _judge(self, obs: Obs, code: int, args: list, outs: list) -> None:
        op = obs.op
        if op == "getState":
            if code == OK and outs and isinstance(outs[0], int):
                self._on_state(Obs(obs.seq, op, obs.t_start, obs.t_end, outs[0]))
            return
        if op == "getActiveAlarm":
            if code == OK and outs and isinstance(outs[0], list):
                self._on_alarms(obs, outs[0])
            return
        if op in _GETTERS:
            self._judge_getter_in_alarm(obs, code)
            if code == OK:
                self._on_getter(obs, outs)
            return
        invalid = self._argument_problem(op, args)
        if invalid:
            self._client_finding("CLIENT.INVALID_ARGUMENT", obs, invalid)
        if op in MOTIONS:
            self._on_motion(obs, code, args, invalid)
        elif op in ("servoON", "servoOFF"):
            self._on_servo(obs, code)
        elif op in FLOW_OPERATIONS:
            self._on_flow(obs, code)
        if op in SETTINGS or op.startswith(("setSpeed", "setAccelTime")):
            self._on_setter(obs, code, args, invalid)


def _set_aside_text(tally) -> str:
    """Why a rule's violations were set aside (the first of them)."""
    v, shown = tally.set_aside[0]
    return (
        f"{len(tally.set_aside)} violation(s) set aside: call #{v.seq} {v.op} "
        f"is explained as well by {shown.rule_id}, which call #{shown.seq} "
        f"{shown.op} showed broken ({shown.what})"
    )


def in_spec_order(rule_ids: Iterable[str]) -> tuple[str, ...]:
    """``rule_ids`` in the catalogue's order, with the rules of one topic of a
    section together, numbered ones by their number (``COMMON.SERVO.1``,
    ``.2``, ``.3``). Raises ``KeyError`` for an id the catalogue lacks."""
    catalogue = load_catalogue()
    position = {rule_id: i for i, rule_id in enumerate(catalogue.ids())}
    topic_at: dict[tuple[str, str], int] = {}
    for rule in catalogue:
        topic_at.setdefault(
            (rule.section, rule.id.rpartition(".")[0]), position[rule.id]
        )

    def key(rule_id: str) -> tuple[int, int]:
        topic, _, last = rule_id.rpartition(".")
        section = catalogue.get(rule_id).section
        return (
            topic_at[(section, topic)],
            int(last) if last.isdigit() else position[rule_id],
        )

    return tuple(sorted(set(rule_ids), key=key))


# Every rule the verifier can judge from traffic: the rules its families
# declare (each family module's RULES); the others need the arm observed in
# motion or provoked, which only the suite does. In spec order: the tallies,
# and so report.json's "exercised_rules", list the rules in this order.
JUDGED_RULES: tuple[str, ...] = in_spec_order(
    rule
    for family in Verifier.__bases__
    for rule in sys.modules[family.__module__].RULES
)
Verifier.judged_rules = JUDGED_RULES
