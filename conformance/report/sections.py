"""The spec's sections, by the number rules.toml gives each rule, with titles."""

from __future__ import annotations

# Headings of shared/spec/interface.md, as the reports group rules under them.
SECTION_TITLES: dict[str, str] = {
    "1.1": "Return codes",
    "1.2": "State bits",
    "1.3": "Alarm codes",
    "2": "Common interface",
    "3.1": "Motions",
    "3.2": "Axis-count rules for Cartesian motions",
    "3.3": "Flow control",
    "3.4": "Settings",
    "4": "Servo level: data ports",
    "5": "Levels and profiles",
}


def section_title(number: str) -> str:
    """``"3.3 Flow control"``; the bare number for a section not listed."""
    title = SECTION_TITLES.get(number)
    return f"{number} {title}" if title else number
