"""``jara-conform discover``: list the RT components of a naming service that
provide a JARA_ARM interface, with their ports."""

from __future__ import annotations

from conformance.link.client import deadline_s
from conformance.openrtm.discovery import (
    DiscoveryError,
    discover,
    format_component,
    parse_naming,
)
from conformance.suite import console


def discover_command(naming: str, timeout_scale: float) -> int:
    """``jara-conform discover``: 0 when some component provides JARA_ARM,
    1 when none does, 2 when the naming service cannot be read."""
    try:
        found, problems, total = discover(naming, deadline_s(timeout_scale))
    except (DiscoveryError, ValueError) as exc:
        console.line(f"jara-conform discover: {exc}", err=True)
        return 2
    for info in found:
        for text in format_component(info):
            console.line(text)
    for problem in problems:
        console.line(f"jara-conform discover: warning: {problem}", err=True)
    console.line(
        f"{len(found)} of {total} component{'s' if total != 1 else ''} at "
        f"{parse_naming(naming)} provide a JARA_ARM interface"
    )
    return 0 if found else 1
