"""Verdict order, aggregation and the summary, as the contract states them."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from conformance.spec.verdicts import ORDER, Verdict, exit_code, summarise, worst

V = Verdict
verdicts = st.sampled_from(list(Verdict))


def test_worst_follows_the_contract_order() -> None:
    assert [v.value for v in ORDER] == [
        "fail",
        "error",
        "warning",
        "pass",
        "not_applicable",
        "skipped",
    ]
    for better, worse in itertools.combinations(reversed(ORDER), 2):
        assert worst([better, worse]) is worse
    assert worst([]) is V.SKIPPED
    assert worst(["pass", "warning"]) is V.WARNING


@given(st.lists(verdicts, min_size=1))
def test_worst_is_a_member_and_no_better_than_any(found: list[Verdict]) -> None:
    result = worst(found)
    assert result in found
    assert all(ORDER.index(result) <= ORDER.index(v) for v in found)
    assert worst(reversed(found)) is result


def _summary(rule_verdicts, **overrides):
    options = dict(
        completed=True, level="strict", narrowed=False, quick=False,
        rules_without_case=(),
    )  # fmt: skip
    options.update(overrides)
    return summarise(rule_verdicts, **options)


def test_a_clean_strict_run_is_conformant_and_certifiable() -> None:
    summary = _summary({"RET.1": V.PASS, "MID.GRIP.1": V.NOT_APPLICABLE})
    assert summary.completed and summary.conformant and summary.certifiable
    assert summary.not_certifiable_because == []
    assert summary.counts == {
        "pass": 1,
        "fail": 0,
        "warning": 0,
        "not_applicable": 1,
        "error": 0,
        "skipped": 0,
    }
    assert exit_code(summary) == 0


def test_warnings_are_conformant() -> None:
    summary = _summary({"RET.1": V.WARNING}, level="lenient")
    assert summary.conformant and not summary.certifiable
    assert exit_code(summary) == 0
    assert any("lenient" in r for r in summary.not_certifiable_because)


@pytest.mark.parametrize("bad", [V.FAIL, V.ERROR])
def test_a_fail_or_error_is_not_conformant(bad: Verdict) -> None:
    summary = _summary({"RET.1": V.PASS, "MID.FLOW.3": bad})
    assert summary.completed and not summary.conformant and not summary.certifiable
    assert exit_code(summary) == 1
    assert any("MID.FLOW.3" in r for r in summary.not_certifiable_because)


def test_an_aborted_run_exits_2_even_when_all_passed() -> None:
    summary = _summary({"RET.1": V.PASS}, completed=False)
    assert not summary.conformant and not summary.certifiable
    assert exit_code(summary) == 2
    assert any("did not complete" in r for r in summary.not_certifiable_because)


@pytest.mark.parametrize(
    ("override", "word"),
    [
        ({"narrowed": True}, "--rules"),
        ({"quick": True}, "--quick"),
        ({"level": "lenient"}, "lenient"),
        ({"rules_without_case": ["PORT.FB.1"]}, "PORT.FB.1"),
    ],
)
def test_each_reason_against_certification_is_named(override, word) -> None:
    verdicts_ = {"RET.1": V.PASS, "PORT.FB.1": V.SKIPPED}
    summary = _summary(verdicts_, **override)
    assert summary.conformant and not summary.certifiable
    assert len(summary.not_certifiable_because) == 1
    assert word in summary.not_certifiable_because[0]


def test_a_caseless_rule_that_is_not_applicable_does_not_block() -> None:
    summary = _summary(
        {"RET.1": V.PASS, "PORT.FB.1": V.NOT_APPLICABLE},
        rules_without_case=["PORT.FB.1"],
    )
    assert summary.certifiable


def test_all_reasons_together() -> None:
    summary = _summary(
        {"RET.1": V.FAIL, "RET.2": V.ERROR, "RET.3": V.SKIPPED},
        completed=False,
        level="lenient",
        narrowed=True,
        quick=True,
        rules_without_case=["RET.3"],
    )
    assert len(summary.not_certifiable_because) == 7
    assert exit_code(summary) == 2


def test_summary_rejects_an_unknown_level() -> None:
    with pytest.raises(ValueError, match="level"):
        _summary({}, level="loose")


@given(st.dictionaries(st.sampled_from(["A", "B", "C", "D"]), verdicts))
def test_counts_add_up_and_conformant_means_no_fail_or_error(rule_verdicts) -> None:
    summary = _summary(rule_verdicts)
    assert sum(summary.counts.values()) == len(rule_verdicts)
    assert set(summary.counts) == {v.value for v in Verdict}
    broken = {V.FAIL, V.ERROR} & set(rule_verdicts.values())
    judged = {V.PASS, V.WARNING, V.FAIL} & set(rule_verdicts.values())
    assert summary.conformant is (not broken and bool(judged))
    assert summary.certifiable is (not broken and bool(judged))
    assert exit_code(summary) == (0 if summary.conformant else 1)


@pytest.mark.parametrize(
    "nothing_judged",
    [
        {"RET.1": V.SKIPPED, "RET.2": V.SKIPPED},
        {"RET.1": V.NOT_APPLICABLE, "MID.GRIP.1": V.SKIPPED},
        {},
    ],
)
def test_a_run_that_judged_no_rule_is_never_conformant(nothing_judged) -> None:
    """--exclude-rules '*' once gave `conformant: yes` with 74 rules skipped."""
    summary = _summary(nothing_judged, narrowed=True)
    assert summary.completed
    assert not summary.conformant and not summary.certifiable
    assert exit_code(summary) == 1
    assert any("No rule was judged" in r for r in summary.not_certifiable_because)


def test_one_judged_rule_is_enough_to_be_conformant() -> None:
    for judged in (V.PASS, V.WARNING):
        summary = _summary({"RET.1": judged, "RET.2": V.SKIPPED}, level="lenient")
        assert summary.conformant
        assert not any("No rule" in r for r in summary.not_certifiable_because)
