"""Return codes (spec 1.1): every reply a defined code, NOT_IMPLEMENTED kept.

RET.1: a reply is a defined code (0 to -6) or a maker's code (<= -10000),
never a reserved or positive one, nor an exception the spec does not allow;
a reply that says the link broke (a timeout, a lost connection) is the
link's, not judged. RET.3: an operation that answered NOT_IMPLEMENTED
answers it every time.
"""

from __future__ import annotations

from conformance.spec.vocabulary import (
    BROKEN_LINK,
    NONCONFORMING_REPLIES,
    NOT_IMPLEMENTED,
    classify_code,
    code_name,
)
from conformance.verifier.model import Model, Obs

RULES: tuple[str, ...] = ("RET.1", "RET.3")
# A record names its reply class by value: those that break RET.1, and those
# of a broken link (the link's, not judged).
_BAD_REPLY_CLASSES = frozenset(c.value for c in NONCONFORMING_REPLIES)
_LINK_CLASSES = frozenset(c.value for c in BROKEN_LINK)


class ReturnCodeRules(Model):
    """RET.1 and RET.3, on every reply."""

    def _judge_reply_code(self, obs: Obs, call: dict) -> None:
        code = call.get("code")
        reply_class = str(call.get("reply_class", ""))
        if isinstance(code, int) and not isinstance(code, bool):
            reply_class = classify_code(code).value  # the code decides, not a label
        if reply_class in _LINK_CLASSES:
            self.not_judged += 1
            return
        if reply_class in _BAD_REPLY_CLASSES:
            actual = call.get("exception") or code_name(code)
            self._violate(
                "RET.1",
                obs,
                f"{obs.op} reply",
                "a defined code (0 to -6) or a vendor code <= -10000",
                str(actual),
            )
            return
        if isinstance(code, int):
            self._pass("RET.1")
            codes = self._codes.setdefault(obs.op, set())
            before = set(codes)
            codes.add(code)
            if NOT_IMPLEMENTED in codes and len(codes) > 1:
                if len(before) == 1 or NOT_IMPLEMENTED not in before:
                    others = ", ".join(
                        code_name(c) for c in sorted(codes) if c != NOT_IMPLEMENTED
                    )
                    self._violate(
                        "RET.3",
                        obs,
                        f"{obs.op} reply",
                        "NOT_IMPLEMENTED every time, once it answered it",
                        f"NOT_IMPLEMENTED and {others}",
                    )
            elif code == NOT_IMPLEMENTED and before == {NOT_IMPLEMENTED}:
                self._pass("RET.3")
