"""Why the arm could not be brought to a known state: the error the known-state
reset raises (:class:`ArmStateError`), naming the reply to blame."""

from __future__ import annotations

from conformance.link.client import Reply
from conformance.spec.vocabulary import ReplyClass
from conformance.suite.checks import describe_reply
from conformance.suite.preconditions import NEVER_ANSWERED, Blocker


class ArmStateError(Exception):
    """The arm could not be brought to a known state; ``blocker`` says which
    operation answered what (None where no single reply is to blame)."""

    def __init__(
        self, message: str, blocker: Blocker | None = None, link_broken: bool = False
    ) -> None:
        super().__init__(message)
        self.blocker = blocker
        # The target stopped answering (not a call that outlived its
        # deadline): nothing more can be asked of it.
        self.link_broken = link_broken


def blocker_of(precondition: str, reply: Reply, detail: str = "") -> Blocker:
    """The blocker a reply makes: its operation and what it answered (a call
    that outlived its deadline, or was not made again after one did, is one
    cause: "never answered")."""
    if reply.reply_class == ReplyClass.TIMEOUT:
        phrase = NEVER_ANSWERED
    else:
        phrase = describe_reply(reply)
    return Blocker(precondition, reply.record.op, phrase + detail)
