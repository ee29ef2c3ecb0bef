"""Read-back: a getter returns what its setter set, and a refusal keeps it.

Each setting (:data:`~.model.SETTINGS`) is known once the traffic shows it:
from an OK set, or from a read. A later read must give the value set
(COMMON.LIMIT.2, MID.SPEED.3, MID.SPEED.4, MID.ACCEL.1, MID.LIMIT.1,
MID.FRAME.1, MID.HOME.1), and, after a refused set, the value held before
(RET.2: a refusal changes nothing). A set that overlapped the read, or one
whose reply never came, leaves the value unknown until the next read.
"""

from __future__ import annotations

from conformance.spec.vocabulary import OK
from conformance.verifier.model import SETTINGS, Model, Obs
from conformance.verifier.values import same_value

RULES: tuple[str, ...] = (
    "RET.2",
    *dict.fromkeys(rule for _getter, rule in SETTINGS.values()),
)


class ReadbackRules(Model):
    """Judge each read of a setting; note each set."""

    def _judge_readback(self, obs: Obs, setter: str, outs: list) -> None:
        setting = self._settings[setter]
        _getter, rule = SETTINGS[setter]
        value = (
            outs if setter == "setSoftLimitCartesian" else (outs[0] if outs else None)
        )
        if self._caused_since((setter,), obs.t_start):
            setting.known, setting.known_seq, setting.from_set = value, obs.seq, False
            setting.refused = []
            setting.overlapped = True
            return  # a set overlapped this read: either value may be right
        if setting.known is not None:
            refused_other = [
                (s, a) for s, a in setting.refused if not same_value(a, setting.known)
            ]
            if same_value(value, setting.known):
                if setting.from_set:
                    self._pass(rule)
                if refused_other:
                    self._pass("RET.2")
            elif any(same_value(a, value) for _s, a in setting.refused):
                seq = next(s for s, a in setting.refused if same_value(a, value))
                self._violate(
                    "RET.2",
                    obs,
                    f"{obs.op} after a refused {setter}",
                    f"the value held before: {setting.known}",
                    f"{value} (the refused value)",
                    f"call #{seq} {setter} was refused",
                )
            elif setting.from_set:
                self._violate(
                    rule,
                    obs,
                    f"{obs.op} after {setter} answered OK",
                    f"{setting.known}",
                    f"{value}",
                    f"call #{setting.known_seq} {setter}",
                )
            elif refused_other:
                self._violate(
                    "RET.2",
                    obs,
                    f"{obs.op} after a refused {setter}",
                    f"the value read before: {setting.known}",
                    f"{value}",
                    f"call #{refused_other[0][0]} {setter} was refused",
                )
        setting.known, setting.known_seq, setting.from_set = value, obs.seq, False
        setting.refused = []
        setting.overlapped = False

    def _note_set(self, obs: Obs, code: int, args: list) -> None:
        """A set of a setting (after its own rules are judged): the value
        held from now on, if the traffic tells."""
        op = obs.op
        first = args[0] if args else None
        setting = self._settings[op]
        value = args if op == "setSoftLimitCartesian" else first
        if self._caused_since((op,), obs.t_start):
            setting.known = None  # overlapping sets: unknown which won
            setting.refused = []
        elif code == OK:
            setting.known, setting.known_seq, setting.from_set = (
                value,
                obs.seq,
                True,
            )
            setting.refused = []
            setting.overlapped = False
        elif setting.known is not None:
            setting.refused.append((obs.seq, value))
