"""The figures of report.html drawn while a run goes."""

from __future__ import annotations

from conformance.report.figure_worker import FigureJob, FigureWorker, figure_key
from conformance.report.html import MAX_FIGURES, CaseView, FigureBudget, _figures

AXES = 6


def _records(case_id: str, moving: bool, t0: float = 100.0) -> list[dict]:
    """A case's records: a joint motion and its samples, or two getState calls."""
    out = []
    if moving:
        out.append(
            {
                "type": "call", "seq": 1, "interface": "middle",
                "op": "movePTPJointAbs", "args": [[0.5] * AXES], "code": 0,
                "comment": "", "outs": [], "reply_class": "ok", "exception": None,
                "t_start": t0, "t_end": t0 + 0.001, "wall_start": 0.0,
                "duration_s": 0.001, "case_id": case_id,
            }
        )  # fmt: skip
    for i in range(40):
        t = t0 + 0.01 * i
        if moving:
            out.append(
                {"type": "sample", "t": t, "wall": 0.0, "kind": "joint",
                 "value": [0.5 * i / 39] * AXES, "case_id": case_id}
            )  # fmt: skip
        out.append(
            {"type": "sample", "t": t, "wall": 0.0, "kind": "state",
             "value": 3 if moving and i < 39 else 1, "case_id": case_id}
        )  # fmt: skip
    return out


def test_the_worker_draws_what_report_html_would_draw_itself():
    worker = FigureWorker()
    try:
        own = _records("s3::moves", moving=True)
        job = FigureJob("s3::moves", own, [], {"axisNum": AXES}, ("MID.PTP.J.2",))
        worker.submit(job)
        drawn = worker.finish(wait_s=60.0)
    finally:
        worker.stop()
    assert worker.process is not None and worker.process.poll() is not None
    assert not worker.errors
    plot = drawn[figure_key("s3::moves", ["MID.PTP.J.2"])]
    assert plot.svg.startswith("<svg") and "joint positions" in plot.title
    # report.html takes the drawn figure as it is, and draws what it lacks.
    view = CaseView("s3::moves", "fail", {"MID.PTP.J.2": ("fail", "")})
    view.operations = ["movePTPJointAbs"]
    figures = _figures({"s3::moves": view}, {"s3::moves": own}, own, None, drawn)
    assert figures["s3::moves"] is plot
    assert _figures({"s3::moves": view}, {"s3::moves": own}, own, None, {})[
        "s3::moves"
    ].svg.startswith("<svg")


def test_a_worker_that_is_stopped_leaves_nothing_running_and_answers_nothing():
    worker = FigureWorker()
    worker.stop()
    assert worker.process is not None and worker.process.poll() is not None
    worker.submit(FigureJob("x::y", _records("x::y", True), [], None, ()))
    assert worker.finish(wait_s=0.1) == {}


def test_the_budget_foresees_every_figure_report_html_chooses():
    """Cases in run order: passing motion cases, some that fail late, still
    cases. Each figure _figures takes was asked for when its case ended."""
    budget = FigureBudget()
    cases: dict[str, CaseView] = {}
    by_case: dict[str, list[dict]] = {}
    records: list[dict] = []
    wanted = set()
    plan = [("still", "pass")] * 3 + [("moves", "pass")] * 30
    plan += [("moves", "fail")] * 5 + [("still", "pass")] * 10
    for i, (kind, verdict) in enumerate(plan):
        case_id = f"c{i:02d}::{kind}"
        own = _records(case_id, kind == "moves", t0=100.0 + i)
        view = CaseView(case_id, verdict, {"MID.PTP.J.2": (verdict, "")})
        view.operations = ["movePTPJointAbs"] if kind == "moves" else ["getState"]
        cases[case_id], by_case[case_id] = view, own
        records += own
        if budget.wants(verdict, view.operations):
            wanted.add(case_id)
    # The figures themselves are not drawn here: a stand-in for every case.
    stand_in = {figure_key(c, [r for r, (v, _m) in v.rules.items() if v == "fail"]):
                object() for c, v in cases.items()}  # fmt: skip
    chosen = _figures(cases, by_case, records, None, stand_in)
    assert len(chosen) == MAX_FIGURES
    assert set(chosen) <= wanted
    assert {c for c in chosen if c.endswith("moves") and cases[c].verdict == "fail"}
    assert len(wanted) <= 2 * MAX_FIGURES
