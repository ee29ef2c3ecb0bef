"""The protocol verifier: judging calls and replies from traffic alone.

Owns the traffic judge (:class:`Verifier`), its model of the arm's state and
the rule families it judges. It is fed one call at a time, by the proxy's
judge process or from a recorded trace (:mod:`conformance.traffic`).

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`. Never the suite, the report writers or the
traffic commands.
"""
