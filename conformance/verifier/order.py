"""Feeding a whole trace: its calls in the order the proxy would have fed them.

A trace holds calls in the order they were recorded; the verifier is fed in
the order they ended, each with the operations still in flight then
(:func:`ordered_calls`), so that a trace judged offline (:func:`verify_calls`)
gives the verdicts the proxy gave live.
"""

from __future__ import annotations

from conformance.verifier.findings import Finding
from conformance.verifier.judge import Verifier
from conformance.verifier.values import as_number


def ordered_calls(calls: list[dict]) -> list[tuple[dict, tuple[str, ...]]]:
    """The calls of a trace in the order the verifier is fed (by end, then
    seq), each with the operations still in flight when it ended: started
    before its end and ending after it, as the proxy sees them live."""
    readable = [
        c
        for c in calls
        if as_number(c.get("t_start")) is not None
        and as_number(c.get("t_end")) is not None
    ]
    readable.sort(key=lambda c: (float(c["t_end"]), int(c.get("seq") or 0)))
    # One sweep over starts and ends; at equal times an end goes first, since
    # a call that starts exactly when another ends was not in flight.
    events = []
    for i, c in enumerate(readable):
        events.append((float(c["t_start"]), 1, i))
        events.append((float(c["t_end"]), 0, i))
    events.sort()
    active: set[int] = set()
    flying: dict[int, tuple[str, ...]] = {}
    for t, kind, i in events:
        if kind == 1:
            active.add(i)
            continue
        active.discard(i)
        flying[i] = tuple(
            str(readable[j].get("op"))
            for j in active
            if float(readable[j]["t_end"]) > t
        )
    return [(c, flying[i]) for i, c in enumerate(readable)]


def verify_calls(verifier: Verifier, calls: list[dict]) -> list[Finding]:
    """Feed a whole trace's calls; returns every finding in order."""
    found: list[Finding] = []
    for call, flying in ordered_calls(calls):
        found.extend(verifier.feed(call, flying))
    return found
