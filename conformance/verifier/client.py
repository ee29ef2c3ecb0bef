"""Client findings: calls that show the application misusing the interface.

Besides the arm's violations, the verifier reports what the application did
wrong by its own view of the arm (what it set and read itself): a motion
before any setSpeed of its kind, a motion right after a refusal it did not
handle, servoOFF while moving, a motion with the servo off or during an
alarm, an invalid argument (:data:`~.findings.CLIENT_FINDINGS`). They are
not rule verdicts: the spec binds the arm.
"""

from __future__ import annotations

from conformance.spec.vocabulary import (
    CARTESIAN_SPEED_MOTIONS,
    GETTERS,
    JOINT_SPEED_MOTIONS,
    OK,
    STATE_ALARM,
    STATE_MOVING,
    STATE_SERVO,
    code_name,
)
from conformance.verifier.findings import ClientFinding
from conformance.verifier.model import MOTIONS, Model, Obs

# Client findings are no rule verdicts (the spec binds the arm).
RULES: tuple[str, ...] = ()
_GETTERS = frozenset(GETTERS)


class ClientView(Model):
    """Keep the client's own view of the arm; find its misuse, call by call."""

    def _client_finding(self, kind: str, obs: Obs, detail: str) -> None:
        self.client_counts[kind] += 1
        finding = ClientFinding(kind, obs.seq, obs.op, detail)
        self.client_findings.append(finding)
        self._found.append(finding)

    def _client_before(self, obs: Obs, call: dict) -> None:
        view = self._client
        op = obs.op
        if op in MOTIONS:
            kind = (
                "joint"
                if op in JOINT_SPEED_MOTIONS
                else "cartesian"
                if op in CARTESIAN_SPEED_MOTIONS
                else None
            )
            if kind and kind not in view["speed"]:
                setter = "setSpeedJoint" if kind == "joint" else "setSpeedCartesian"
                self._client_finding(
                    "CLIENT.SPEED_NOT_SET",
                    obs,
                    f"no {setter} was accepted before it (the initial ratio is 0 %)",
                )
                view["speed"].add(kind)  # said once per kind
            refusal = view["refusal"]
            if refusal is not None:
                seq, refused_op, code = refusal
                self._client_finding(
                    "CLIENT.REFUSAL_IGNORED",
                    obs,
                    f"sent right after call #{seq} {refused_op} answered "
                    f"{code_name(code)}, with no call to handle it",
                )
            if view["servo_off"]:
                self._client_finding(
                    "CLIENT.MOTION_SERVO_OFF",
                    obs,
                    "the servo was off (no servoON since)",
                )
            elif view["alarm"]:
                self._client_finding(
                    "CLIENT.MOTION_IN_ALARM",
                    obs,
                    "an alarm had been read (no clearAlarms since)",
                )
        if op == "servoOFF" and view["moving"]:
            self._client_finding(
                "CLIENT.SERVO_OFF_WHILE_MOVING",
                obs,
                "the arm was last seen moving (or a motion was accepted since it "
                "was seen at rest) and no stop was sent",
            )

    def _client_after(self, obs: Obs, code: int | None, call: dict) -> None:
        view = self._client
        op = obs.op
        outs = call.get("outs") or []
        view["refusal"] = (
            (obs.seq, op, code)
            if code is not None and code != OK and op not in _GETTERS
            else None
        )
        if code != OK:
            return
        if op == "setSpeedJoint":
            view["speed"].add("joint")
        elif op == "setSpeedCartesian":
            view["speed"].add("cartesian")
        elif op == "servoOFF":
            view["servo_off"], view["moving"] = True, False
        elif op == "servoON":
            view["servo_off"] = False
        elif op == "clearAlarms":
            view["alarm"] = False
        elif op == "stop":
            view["moving"] = False
        elif op in MOTIONS:
            view["moving"] = True
        elif op == "getState" and outs and isinstance(outs[0], int):
            state = outs[0]
            view["servo_off"] = not state & STATE_SERVO
            view["alarm"] = bool(state & STATE_ALARM)
            view["moving"] = bool(state & STATE_MOVING)
        elif op == "getActiveAlarm" and outs and isinstance(outs[0], list):
            view["alarm"] = bool(outs[0])
