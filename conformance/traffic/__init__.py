"""The protocol verifier's commands: judging traffic live or from a trace.

Owns ``jara-conform proxy`` (:mod:`.proxy`: a forwarding servant between an
application and an arm) and its judge process (:mod:`.judge_process`: records
the traffic to a trace, feeds it to the verifier, writes its reports), and
``jara-conform verify`` (:mod:`.recorded`: judging a recorded trace).

These sit above the report writers because they write the verifier's
reports; the judging itself is :mod:`conformance.verifier`'s.

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`, :mod:`conformance.verifier`,
:mod:`conformance.report`. Never the suite.
Start reading at :mod:`.proxy`.
"""
