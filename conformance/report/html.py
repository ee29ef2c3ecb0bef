"""``report.html``: one self-contained page for a person (no network).

Built from the report (the ``report.json`` dict) and the run's records (calls
and samples, the ``to_json`` forms, live or read back from ``trace.mcap``):
a header with the arm, target, suite, level, profile, seed, date and the
verdict as a badge (and why the run is not certifiable); the rules grouped by
the spec's sections, filterable by verdict; a coverage matrix of the 44
operations against verdicts; each failure with expected against actual, the
calls that led to it and the command that reruns it; plots of the motions.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from importlib import resources

import jinja2

from conformance.report.expectations import ExpectationResult
from conformance.report.figure_worker import figure_key
from conformance.report.json_report import write_text_atomic
from conformance.report.panels import rule_panels
from conformance.report.sections import section_title
from conformance.spec.profile import DEFAULT_CMD_CYCLE_UNIT
from conformance.spec.verdicts import ORDER, Verdict, worst
from conformance.spec.vocabulary import (
    ALL_OPERATIONS,
    COMMON_OPERATIONS,
    MOTION_OPERATIONS,
    code_name,
)

# Figures cost ~0.1-0.3 s each: every case that did not pass gets its own,
# passing cases share what is left of this budget (FigureBudget).
MAX_FIGURES = 24
MAX_CALLS_SHOWN = 80  # per failure: the last calls of the case
ARG_TEXT_CHARS = 160
MS_PER_S = 1000.0
NOT_PASSED = ("fail", "error", "warning")
# A case that called one of these moved the arm (its picture tells more).
MOVING_OPERATIONS = frozenset(MOTION_OPERATIONS)
VERDICT_LABELS = {
    "pass": "pass",
    "fail": "fail",
    "error": "error",
    "warning": "warning",
    "not_applicable": "not applicable",
    "skipped": "skipped",
}


@dataclass
class CaseView:
    case_id: str
    verdict: str
    rules: dict[str, tuple[str, str]] = field(default_factory=dict)  # id -> v, msg
    duration_s: float = 0.0
    operations: list[str] = field(default_factory=list)


def _environment() -> jinja2.Environment:
    templates = resources.files("conformance.report").joinpath("templates")
    env = jinja2.Environment(
        loader=jinja2.FunctionLoader(
            lambda name: templates.joinpath(name).read_text("utf-8")
        ),
        autoescape=jinja2.select_autoescape(default=True, default_for_string=True),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["label"] = lambda v: VERDICT_LABELS.get(v, v)
    return env


def parse_message(message: str) -> dict[str, str]:
    """Split a check's message (conformance.suite.checks) into what/expected/actual."""
    out = {"what": "", "expected": "", "actual": "", "rest": ""}
    rest = []
    for i, line in enumerate(message.splitlines()):
        text = line.strip()
        if text.startswith("expected:"):
            out["expected"] = text[len("expected:") :].strip()
        elif text.startswith("actual:"):
            out["actual"] = text[len("actual:") :].strip()
        elif i == 0:
            out["what"] = text
        elif text:
            rest.append(text)
    out["rest"] = "\n".join(rest)
    return out


def _cases(report: dict) -> dict[str, CaseView]:
    cases: dict[str, CaseView] = {}
    for rule in report["rules"]:
        for case in rule.get("cases", []):
            view = cases.setdefault(
                case["id"],
                CaseView(case["id"], case["verdict"], {}, case.get("duration_s", 0.0)),
            )
            view.rules[rule["id"]] = (case["verdict"], case.get("message", ""))
            view.verdict = worst(v for v, _ in view.rules.values()).value
            view.operations = sorted(set(view.operations) | set(case["operations"]))
    return cases


def _coverage(report: dict, cases: dict[str, CaseView], records: list[dict]):
    """Rows of the operations matrix: op, interface, counts per verdict, calls."""
    calls = defaultdict(int)
    for rec in records:
        if rec.get("type") == "call":
            calls[rec["op"]] += 1
    named = defaultdict(int)
    for rule in report["rules"]:
        for op in rule.get("operations", []):
            named[op] += 1
    rows = []
    for op in ALL_OPERATIONS:
        counts = dict.fromkeys((v.value for v in ORDER), 0)
        for case in cases.values():
            if op in case.operations:
                counts[case.verdict] += 1
        rows.append(
            {
                "op": op,
                "interface": "Common" if op in COMMON_OPERATIONS else "Middle",
                "counts": counts,
                "calls": calls[op],
                "rules": named[op],
                "verdict": worst(v for v, n in counts.items() if n).value
                if any(counts.values())
                else "",
            }
        )
    return rows


def _reply_text(call: dict) -> str:
    if call.get("exception") or call.get("code") is None:
        return f"{call.get('reply_class', '?').upper()} {call.get('exception') or ''}"
    text = code_name(call["code"])
    if call.get("comment"):
        text += f' "{call["comment"]}"'
    if call.get("outs"):
        text += " → " + _compact(call["outs"])
    return text


def _compact(value) -> str:
    text = json.dumps(value, ensure_ascii=False, separators=(",", ":"))
    if len(text) > ARG_TEXT_CHARS:
        text = text[: ARG_TEXT_CHARS - 1] + "…"
    return text


def _call_rows(calls: list[dict]) -> tuple[list[dict], int]:
    shown = calls[-MAX_CALLS_SHOWN:]
    t0 = calls[0]["t_start"] if calls else 0.0
    rows = [
        {
            "seq": c.get("seq"),
            "t_ms": (c["t_start"] - t0) * MS_PER_S,
            "op": c["op"],
            "args": _compact(c.get("args", [])),
            "reply": _reply_text(c),
            "ok": c.get("code") == 0,
            "duration_ms": (c["t_end"] - c["t_start"]) * MS_PER_S,
        }
        for c in shown
    ]
    return rows, len(calls) - len(shown)


def _figures(
    cases: dict[str, CaseView],
    by_case: dict[str, list[dict]],
    records: list[dict],
    manip_info: dict | None,
    drawn: dict | None = None,
) -> dict[str, object]:
    """Each case's picture, by case id: every case that did not pass gets one
    with the panels of the rules it did not pass (a flat state series too);
    passing cases share what is left of MAX_FIGURES, those that moved the arm
    first, each group in the order the cases ran. ``drawn`` holds figures
    drawn while the run went (:mod:`conformance.report.figure_worker`), by
    :func:`~conformance.report.figure_worker.figure_key`; what it lacks is
    drawn here."""
    first_index = {}
    for i, rec in enumerate(records):
        first_index.setdefault(rec.get("case_id"), i)
    # Cases that did not pass first, then those that moved the arm, then the
    # rest: the budget goes where a picture tells the most.
    ordered = sorted(
        cases.values(),
        key=lambda c: (
            c.verdict not in NOT_PASSED,
            not MOVING_OPERATIONS.intersection(c.operations),
            first_index.get(c.case_id, len(records)),
        ),
    )
    figures: dict[str, object] = {}
    for case in ordered:
        if len(figures) >= MAX_FIGURES and case.verdict not in NOT_PASSED:
            break
        own = by_case.get(case.case_id, [])
        if not own:
            continue
        unpassed = [r for r, (v, _msg) in case.rules.items() if v in NOT_PASSED]
        key = figure_key(case.case_id, unpassed)
        if drawn is not None and key in drawn:
            figure = drawn[key]
        else:
            # Not drawn while the run went (the worker fell behind or died):
            # lazy: plots imports matplotlib (a second), only for such a figure
            from conformance.report.plots import case_figure, series_of

            context = records[: first_index.get(case.case_id, 0)]
            series = series_of(own, context, manip_info)
            figure = case_figure(case.case_id, series, unpassed)
        if figure is not None:
            figures[case.case_id] = figure
    return figures


class FigureBudget:
    """Which cases will get a picture, decided case by case as they end, so
    that their figures can be drawn while the run goes.

    It keeps the rule of :func:`_figures` from the side of a run that does not
    know the cases still to come: every case that did not pass; the passing
    ones that moved the arm while the budget, less the cases not passed so
    far, has room (in the order they ran, they are the ones :func:`_figures`
    takes); and the passing ones that did not while nothing else has filled
    it (they are taken only where too few cases moved the arm). What it did
    not foresee, :func:`_figures` draws itself.
    """

    def __init__(self) -> None:
        self.unpassed = 0
        self.moving = 0
        self.still = 0

    def wants(self, verdict: str, operations, empty: int = 0) -> bool:
        """Whether the case that just ended gets a figure; ``empty`` is how
        many of those asked for so far turned out to have nothing to draw
        (they take no room)."""
        if verdict in NOT_PASSED:
            self.unpassed += 1
            return True
        if MOVING_OPERATIONS.intersection(operations):
            if self.unpassed + self.moving - empty >= MAX_FIGURES:
                return False
            self.moving += 1
            return True
        if self.unpassed + self.moving + self.still - empty >= MAX_FIGURES:
            return False
        self.still += 1
        return True


def _badge(report: dict) -> tuple[str, str]:
    summary = report["summary"]
    if report.get("kind") == "verifier":  # judges traffic, claims nothing
        failed = summary["counts"].get("fail", 0)
        return (
            "verifier" if not failed else "failing",
            f"VERIFIER · {summary.get('exercised', 0)} RULES EXERCISED · "
            f"{failed} VIOLATED",
        )
    if not summary["completed"]:
        return "incomplete", "NOT COMPLETED"
    if summary["conformant"] and summary["certifiable"]:
        return "certifiable", "CONFORMANT · CERTIFIABLE"
    if summary["conformant"]:
        return "conformant", "CONFORMANT · NOT CERTIFIABLE"
    return "failing", "NOT CONFORMANT"


def render_html(
    report: dict,
    records: list[dict],
    trace_note: str = "",
    plots: bool = True,
    drawn: dict | None = None,
) -> str:
    """The page's text. ``trace_note`` says when the trace was incomplete.
    Without ``plots`` (an interrupted run, which must end at once) no figure
    is drawn and matplotlib is not loaded; each failure card says so."""
    panels_of = rule_panels if plots else (lambda rule_id: None)  # template: why
    cases = _cases(report)
    by_case: dict[str, list[dict]] = defaultdict(list)
    for rec in records:
        by_case[rec.get("case_id")].append(rec)
    sections: dict[str, list[dict]] = {}
    for rule in report["rules"]:
        sections.setdefault(rule.get("section", ""), []).append(rule)
    info = report["target"].get("manip_info") or {}
    figures = _figures(cases, by_case, records, info, drawn) if plots else {}
    failures = []
    for rule in report["rules"]:
        for case in rule.get("cases", []):
            if case["verdict"] not in ("fail", "error"):
                continue
            calls = [r for r in by_case.get(case["id"], []) if r.get("type") == "call"]
            rows, omitted = _call_rows(calls)
            failures.append(
                {
                    "rule": rule,
                    "case": case,
                    "parsed": parse_message(case.get("message", "")),
                    "calls": rows,
                    "omitted": omitted,
                    "figure": figures.get(case["id"]),
                    "panels": panels_of(rule["id"]),
                }
            )
    failing_ids = {f["case"]["id"] for f in failures}
    motion_figures = [
        (case_id, fig)
        for case_id, fig in figures.items()
        if case_id not in failing_ids and fig.svg
    ]
    expectations = None
    if report.get("expectations"):
        expectations = ExpectationResult.from_json(report["expectations"])
    css_class, badge = _badge(report)
    env = _environment()
    return env.get_template("report.html.j2").render(
        report=report,
        info=info,
        # The spec's Ruling; report.json does not say a profile's other unit.
        cmd_cycle_unit=DEFAULT_CMD_CYCLE_UNIT,
        badge=badge,
        badge_class=css_class,
        sections=[(section_title(k), v) for k, v in sections.items()],
        verdicts=[v.value for v in ORDER],
        coverage=_coverage(report, cases, records),
        failures=failures,
        motion_figures=motion_figures,
        expectations=expectations,
        expectation_by_rule={e.rule_id: e for e in expectations.entries}
        if expectations
        else {},
        calls_total=sum(1 for r in records if r.get("type") == "call"),
        samples_total=sum(1 for r in records if r.get("type") == "sample"),
        trace_note=trace_note,
        Verdict=Verdict,
    )


def write_html(
    report: dict,
    records: list[dict],
    path,
    trace_note: str = "",
    plots: bool = True,
    drawn: dict | None = None,
):
    write_text_atomic(path, render_html(report, records, trace_note, plots, drawn))
    return path
