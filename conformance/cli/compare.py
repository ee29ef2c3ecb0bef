"""``jara-conform compare A B``: two run reports, or two fleet reports."""

from __future__ import annotations

from conformance.fleet.compare import compare_fleet_command, is_fleet_report
from conformance.report.compare import EXIT_USAGE, compare_runs_command
from conformance.suite import console


def compare_command(a_source: str, b_source: str) -> int:
    """0 when B is not worse than A, 1 when it is, 2 for bad input."""
    fleets = is_fleet_report(a_source), is_fleet_report(b_source)
    if all(fleets):
        return compare_fleet_command(a_source, b_source)
    if any(fleets):
        console.line(
            "jara-conform compare: give two run reports or two fleet reports, "
            "not one of each",
            err=True,
        )
        return EXIT_USAGE
    return compare_runs_command(a_source, b_source)
