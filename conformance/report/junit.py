"""``junit.xml``: the run's verdicts as JUnit test results, for CI viewers.

One ``<testsuite>`` per spec section; one ``<testcase>`` per case and rule it
judged, its ``classname`` the rule id and its ``name`` the case id (a rule no
case judged gets one testcase named after its reason). Verdicts map so that a
viewer never shows as passed what did not pass:

``pass``, ``warning``  passed (a warning says so in ``system-out``)
``fail``               ``<failure>`` with the message
``error``              ``<error>`` with the message
``not_applicable``, ``skipped``  ``<skipped>`` with the reason

With known deviations (``--expect``), an expected verdict is shown as skipped
(``type="expected"``, as pytest shows an xfail) and an unexpected pass as a
failure, so the viewer agrees with the exit status.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from conformance.report.expectations import EXPECTED, UNEXPECTED_PASS
from conformance.report.json_report import write_text_atomic
from conformance.report.sections import section_title

SUITE_NAME = "jara-conformance"
_SHORT_MESSAGE_CHARS = 200  # the message attribute; the whole text is the body


def _first_line(text: str) -> str:
    line = text.strip().splitlines()[0] if text.strip() else ""
    return line[:_SHORT_MESSAGE_CHARS]


def _xml_text(text: str) -> str:
    # XML 1.0 cannot hold most control characters, even escaped.
    return "".join(
        ch if ch in "\t\n\r" or ord(ch) >= 0x20 else f"\\x{ord(ch):02x}" for ch in text
    )


def _expectations(report: dict) -> dict[str, dict]:
    data = report.get("expectations") or {}
    return {e["rule_id"]: e for e in data.get("entries", [])}


def _testcase(rule: dict, case: dict | None, expectation: dict | None) -> ET.Element:
    name = case["id"] if case else f"({rule.get('message') or 'no case'})"
    verdict = case["verdict"] if case else rule["verdict"]
    message = (case.get("message") if case else rule.get("message")) or ""
    element = ET.Element(
        "testcase",
        {
            "classname": rule["id"],
            "name": name,
            "time": f"{(case or {}).get('duration_s', 0.0):.3f}",
        },
    )
    rule_verdict_expected = (
        expectation is not None
        and expectation["status"] == EXPECTED
        and verdict == expectation["expected"]
    )
    if rule_verdict_expected:
        child = ET.SubElement(
            element,
            "skipped",
            {
                "type": "expected",
                "message": _xml_text(
                    f"expected {verdict}: {expectation['reason']}"[
                        :_SHORT_MESSAGE_CHARS
                    ]
                ),
            },
        )
        child.text = _xml_text(message)
    elif verdict in ("fail", "error"):
        tag = "failure" if verdict == "fail" else "error"
        child = ET.SubElement(
            element, tag, {"type": verdict, "message": _xml_text(_first_line(message))}
        )
        child.text = _xml_text(message)
    elif verdict in ("not_applicable", "skipped"):
        child = ET.SubElement(
            element,
            "skipped",
            {
                "type": verdict,
                "message": _xml_text(f"{verdict}: {_first_line(message)}"),
            },
        )
        child.text = _xml_text(message)
    elif (
        expectation is not None
        and expectation["status"] == UNEXPECTED_PASS
        and verdict == expectation["actual"]
    ):
        child = ET.SubElement(
            element,
            "failure",
            {
                "type": "unexpected_pass",
                "message": _xml_text(
                    f"expected {expectation['expected']} ({expectation['reason']}), "
                    f"got {verdict}: update the expectations file"
                ),
            },
        )
    if verdict == "warning":
        out = ET.SubElement(element, "system-out")
        out.text = _xml_text(f"warning (passes only leniently): {message}")
    if rule.get("rerun") and verdict in ("fail", "error"):
        err = ET.SubElement(element, "system-err")
        err.text = _xml_text(f"rerun: {rule['rerun']}")
    return element


def build_junit(report: dict) -> ET.ElementTree:
    expectations = _expectations(report)
    root = ET.Element("testsuites", {"name": SUITE_NAME})
    suites: dict[str, ET.Element] = {}
    totals = {"tests": 0, "failures": 0, "errors": 0, "skipped": 0, "time": 0.0}
    counts: dict[str, dict] = {}
    for rule in report["rules"]:
        section = rule.get("section", "")
        suite = suites.get(section)
        if suite is None:
            suite = ET.SubElement(
                root,
                "testsuite",
                {"name": section_title(section), "timestamp": report["started"]},
            )
            if not suites:
                _suite_properties(suite, report)
            suites[section] = suite
            counts[section] = dict.fromkeys(totals, 0)
        # A skipped rule (deselected, no case) is one skipped testcase, even
        # when a case of another rule touched it in passing.
        cases = (rule.get("cases") if rule["verdict"] != "skipped" else None) or [None]
        for case in cases:
            element = _testcase(rule, case, expectations.get(rule["id"]))
            suite.append(element)
            tally = counts[section]
            tally["tests"] += 1
            tally["time"] += float(element.get("time", "0"))
            if element.find("failure") is not None:
                tally["failures"] += 1
            elif element.find("error") is not None:
                tally["errors"] += 1
            elif element.find("skipped") is not None:
                tally["skipped"] += 1
    for section, suite in suites.items():
        for key, value in counts[section].items():
            suite.set(key, f"{value:.3f}" if key == "time" else str(value))
            totals[key] += value
    for key, value in totals.items():
        root.set(key, f"{value:.3f}" if key == "time" else str(value))
    ET.indent(root)
    return ET.ElementTree(root)


def _suite_properties(suite: ET.Element, report: dict) -> None:
    properties = ET.SubElement(suite, "properties")
    target = report.get("target", {})
    info = target.get("manip_info") or {}
    values = {
        "suite_version": report["suite"]["version"],
        "target_common": target.get("common") or "",
        "target_middle": target.get("middle") or "",
        "arm": f"{info.get('manufactur', '?')} {info.get('type', '?')}",
        "level": report["level"],
        "profile": report["profile"]["name"],
        "seed": str(report["seed"]),
        "conformant": str(report["summary"]["conformant"]).lower(),
        "certifiable": str(report["summary"]["certifiable"]).lower(),
    }
    for name, value in values.items():
        ET.SubElement(properties, "property", {"name": name, "value": _xml_text(value)})


def write_junit(report: dict, path: Path) -> Path:
    tree = build_junit(report)
    text = ET.tostring(tree.getroot(), encoding="unicode", xml_declaration=True)
    write_text_atomic(path, text + "\n")
    return path
