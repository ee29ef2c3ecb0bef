"""Known deviations (--expect): the file's checks and what each entry comes to."""

from __future__ import annotations

from pathlib import Path

import pytest

from conformance.report.expectations import (
    EXPECTED,
    NOT_CHECKED,
    STALE,
    UNEXPECTED,
    UNEXPECTED_PASS,
    ExpectationsError,
    evaluate,
    exit_status,
    load_expectations,
    terminal_lines,
)
from conformance.spec.verdicts import Summary


def _file(tmp_path: Path, text: str, name: str = "expect.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_loads_toml_and_json(tmp_path):
    toml = _file(tmp_path, '["MID.FLOW.3"]\nverdict = "fail"\nreason = "ticket 1"\n')
    json_file = _file(
        tmp_path, '{"RET.1": {"verdict": "error", "reason": "x"}}', "e.json"
    )
    assert [(e.rule_id, e.verdict.value) for e in load_expectations(toml)] == [
        ("MID.FLOW.3", "fail")
    ]
    assert load_expectations(json_file)[0].rule_id == "RET.1"


@pytest.mark.parametrize(
    "text, words",
    [
        ('["RET.1"]\nverdict = "pass"\nreason = "r"\n', "verdict must be one of"),
        ('["RET.1"]\nverdict = "fail"\n', "needs a reason"),
        ('["RET.1"]\nverdict = "fail"\nreason = "r"\nwhy = 1\n', "unknown keys why"),
        ('"RET.1" = "fail"\n', "give a table"),
        ("not toml [", "not valid TOML"),
    ],
)
def test_bad_files_say_what_is_wrong(tmp_path, text, words):
    with pytest.raises(ExpectationsError, match=words):
        load_expectations(_file(tmp_path, text))


def test_missing_file_is_one_clear_line(tmp_path):
    with pytest.raises(ExpectationsError, match="cannot read it"):
        load_expectations(tmp_path / "absent.toml")


RULES = {
    "A": ("fail", ""),
    "B": ("pass", ""),
    "C": ("skipped", "deselected"),
    "D": ("not_applicable", "no gripper"),
    "E": ("error", ""),
    "F": ("fail", ""),
    "G": ("warning", ""),
}


def _evaluate(tmp_path, text):
    return evaluate(load_expectations(_file(tmp_path, text)), RULES, "expect.toml")


def test_each_entry_gets_its_status(tmp_path):
    result = _evaluate(
        tmp_path,
        '["A"]\nverdict = "fail"\nreason = "known"\n'
        '["B"]\nverdict = "fail"\nreason = "fixed since"\n'
        '["C"]\nverdict = "fail"\nreason = "r"\n'
        '["D"]\nverdict = "fail"\nreason = "r"\n'
        '["E"]\nverdict = "fail"\nreason = "r"\n'
        '["G"]\nverdict = "fail"\nreason = "r"\n'
        '["NO.SUCH.RULE"]\nverdict = "fail"\nreason = "typo"\n',
    )
    status = {e.rule_id: e.status for e in result.entries}
    assert status == {
        "A": EXPECTED,
        "B": UNEXPECTED_PASS,
        "C": NOT_CHECKED,
        "D": STALE,
        "E": UNEXPECTED,
        "G": UNEXPECTED_PASS,
        "NO.SUCH.RULE": STALE,
    }
    assert result.unlisted_failures == ["F"]
    assert not result.gate_passed


def _summary(completed=True, conformant=False) -> Summary:
    return Summary(completed, conformant, False, {})


def test_expected_failures_pass_the_gate(tmp_path):
    result = _evaluate(
        tmp_path,
        '["A"]\nverdict = "fail"\nreason = "r"\n'
        '["E"]\nverdict = "error"\nreason = "r"\n'
        '["F"]\nverdict = "fail"\nreason = "r"\n'
        '["NO.SUCH"]\nverdict = "fail"\nreason = "stale only"\n',
    )
    assert result.gate_passed
    assert exit_status(_summary(), result) == 0
    assert exit_status(_summary(completed=False), result) == 2
    assert exit_status(_summary(), None) == 1
    assert exit_status(_summary(conformant=True), None) == 0
    lines = "\n".join(terminal_lines(result))
    assert "stale" in lines and "expectations gate: passed" in lines


def test_an_unexpected_pass_fails_the_gate(tmp_path):
    result = _evaluate(
        tmp_path,
        '["A"]\nverdict = "fail"\nreason = "r"\n'
        '["E"]\nverdict = "error"\nreason = "r"\n'
        '["F"]\nverdict = "fail"\nreason = "r"\n'
        '["B"]\nverdict = "warning"\nreason = "r"\n',
    )
    assert [e.rule_id for e in result.by_status(UNEXPECTED_PASS)] == ["B"]
    assert exit_status(_summary(), result) == 1
    assert "UNEXPECTED PASS" in "\n".join(terminal_lines(result))
