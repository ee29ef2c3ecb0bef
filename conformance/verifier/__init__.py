"""The protocol verifier: judging calls and replies from traffic alone.

Owns the traffic judge (:class:`Verifier`), its model of the arm's state and
the rule families it judges. It is fed one call at a time, by the proxy's
judge process or from a recorded trace (:mod:`conformance.traffic`).

Start reading at :mod:`.judge` (the :class:`Verifier`, which families judge
a call), then :mod:`.model` (what the traffic proves of the arm's state).
The modules:

- :mod:`.judge` -- :class:`Verifier`, composed of the families below;
  :data:`JUDGED_RULES`, what they declare;
- :mod:`.model` -- the state model: observations, causes, settings,
  expectations, and the helpers verdicts are recorded with;
- :mod:`.findings` -- what is reported: violations, client findings, tallies;
- :mod:`.values` -- reading the values of a recorded call;
- one module per rule family, each a mixin of the model with the rule ids it
  judges in its ``RULES``: :mod:`.codes` (return codes), :mod:`.state_bits`
  (getState), :mod:`.alarms` (getActiveAlarm, getters during an alarm),
  :mod:`.getters` (the getters' values), :mod:`.readback` (a get returns the
  set), :mod:`.arguments` (invalid arguments), :mod:`.motion` (motion
  commands), :mod:`.servo` (servoON, servoOFF), :mod:`.flow` (pause, resume,
  stop), :mod:`.gripper` (the gripper axis at rest), :mod:`.frames`
  (Cartesian feedback across a base offset), :mod:`.setters` (the setters'
  codes);
- :mod:`.client` -- the client's own view, for the client findings;
- :mod:`.order` -- a whole trace's calls, fed in the order they ended.

The reports built from a verifier (report.json, the terminal's summary) are
:mod:`conformance.report.verifier_report`'s; reading a trace and the
``jara-conform verify`` command are :mod:`conformance.traffic.recorded`'s.

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`. Never the suite, the report writers or the
traffic commands.
"""

from conformance.verifier.findings import (
    CLIENT_FINDINGS,
    ClientFinding,
    Finding,
    RuleTally,
    Violation,
)
from conformance.verifier.judge import (
    JUDGED_RULES,
    NOT_EXERCISED,
    NOT_JUDGEABLE,
    Verifier,
)
from conformance.verifier.order import ordered_calls, verify_calls

__all__ = [
    "CLIENT_FINDINGS",
    "JUDGED_RULES",
    "NOT_EXERCISED",
    "NOT_JUDGEABLE",
    "ClientFinding",
    "Finding",
    "RuleTally",
    "Verifier",
    "Violation",
    "ordered_calls",
    "verify_calls",
]
