"""The certification ladder (conformance/spec/ladder.py) on constructed
evidence, and the Judge's notes it rests on (conformance/suite/checks.py)."""

from __future__ import annotations

import pytest
from test_checks import FakeReply

from conformance.spec.ladder import (
    Basis,
    CaseEvidence,
    Ladder,
    RuleEvidence,
    StopBasis,
    build_ladder,
)
from conformance.spec.verdicts import Verdict, opt_in_line, summarise
from conformance.spec.vocabulary import NOT_IMPLEMENTED, OK, VALUE_ERR
from conformance.suite.checks import CheckFailed, Judge, NotApplicable
from conformance.suite.results import OPT_IN_OPTIONS

P, F, W, NA, E, S = (
    Verdict.PASS,
    Verdict.FAIL,
    Verdict.WARNING,
    Verdict.NOT_APPLICABLE,
    Verdict.ERROR,
    Verdict.SKIPPED,
)


def rule(rule_id, *cases, needs=("middle",), **kw) -> RuleEvidence:
    from conformance.spec.verdicts import worst

    verdict = kw.pop("verdict", None) or worst(c.verdict for c in cases)
    return RuleEvidence(rule_id, verdict, needs, tuple(cases), **kw)


def case(verdict, basis=None, left_out_for=None, case_id="c") -> CaseEvidence:
    return CaseEvidence(case_id, verdict, basis, left_out_for)


def not_implemented(rule_id, op) -> StopBasis:
    return StopBasis(rule_id, Basis.NOT_IMPLEMENTED, op)


def ladder(rules, *, profile="full", level="strict", quick=False, **kw) -> Ladder:
    return build_ladder(
        rules,
        profile=profile,
        level=level,
        completed=kw.pop("completed", True),
        narrowed=kw.pop("narrowed", False),
        quick=quick,
        **kw,
    )


def rung(lad: Ladder, profile: str, level: str = "strict"):
    (found,) = [r for r in lad.rungs if (r.profile, r.level) == (profile, level)]
    return found


def lacks(lad: Ladder, profile: str, level: str = "strict") -> dict:
    return {lack.what: lack.rules for lack in rung(lad, profile, level).lacks}


PASSING = rule("COMMON.INFO.1", case(P), needs=())


# -- the basis notes -------------------------------------------------------------


@pytest.mark.parametrize(
    "basis",
    [
        StopBasis("MID.GRIP.1", Basis.NOT_IMPLEMENTED, "openGripper"),
        StopBasis("MID.SPEED.2.joint", Basis.OPTIONAL, "setSpeedCartesian"),
        StopBasis("MID.FRAME.1", Basis.LENIENT),
        StopBasis("STATE.MOVING", Basis.LENIENT_ONLY),
    ],
)
def test_a_basis_reads_back_from_its_note(basis):
    assert StopBasis.parse(basis.note()) == basis
    assert StopBasis.of_case(["other note", basis.note()], basis.verdict) == basis


def test_other_notes_and_stale_bases_are_no_basis():
    assert StopBasis.parse("MID.MOVE.3: the queue took 8 motions") is None
    note = not_implemented("MID.GRIP.1", "openGripper").note()
    # The case's verdict is not what the basis explains: it stopped elsewhere.
    assert StopBasis.of_case([note], Verdict.ERROR) is None
    with pytest.raises(ValueError):
        StopBasis("R.1", Basis.NOT_IMPLEMENTED)  # names no operation


# -- profiles ---------------------------------------------------------------------


def test_a_fail_on_not_implemented_is_lifted_only_where_the_op_is_optional():
    grip = rule("MID.GRIP.1", case(F, not_implemented("MID.GRIP.1", "openGripper")))
    lad = ladder([PASSING, grip])
    assert lacks(lad, "full") == {"fail": ("MID.GRIP.1",)}
    assert lacks(lad, "joint-only") == {"fail": ("MID.GRIP.1",)}
    assert rung(lad, "no-gripper").certifiable
    assert rung(lad, "no-gripper").changed == {"MID.GRIP.1": NA}
    # servo-level has no Middle: the rule does not apply there at all.
    assert rung(lad, "servo-level").certifiable
    assert rung(lad, "servo-level").changed == {}
    assert rung(lad, "servo-level").not_applied == ("MID.GRIP.1",)
    assert lad.nearest.profile == "no-gripper"
    assert [r.profile for r in lad.rungs if r.certifiable] == [
        "no-gripper",
        "servo-level",
    ]


def test_a_fail_without_basis_or_on_a_required_op_stays_everywhere():
    real = rule("MID.GRIP.1", case(F))
    home = rule("MID.HOME.1", case(F, not_implemented("MID.HOME.1", "goHome")))
    common = rule("COMMON.SERVO.1", case(F, not_implemented("X", "servoON")), needs=())
    lad = ladder([PASSING, real, home, common])
    for profile in ("full", "no-gripper", "joint-only"):
        assert lacks(lad, profile)["fail"] == (
            "MID.GRIP.1",
            "MID.HOME.1",
            "COMMON.SERVO.1",
        )
    assert lacks(lad, "servo-level") == {"fail": ("COMMON.SERVO.1",)}
    assert not any(r.holds for r in lad.rungs)


def test_a_not_applicable_on_an_op_the_run_made_optional_fails_where_it_is_required():
    # A run with a vendor profile that made goHome optional.
    home = rule(
        "MID.HOME.1", case(NA, StopBasis("MID.HOME.1", Basis.OPTIONAL, "goHome"))
    )
    lad = ladder([PASSING, home], profile="acme")
    assert lacks(lad, "full") == {"fail": ("MID.HOME.1",)}
    assert rung(lad, "full").changed == {"MID.HOME.1": F}
    assert rung(lad, "servo-level").certifiable


def test_gripper_ops_an_arm_without_gripper_may_leave_stay_optional_everywhere():
    grip = rule(
        "MID.GRIP.1", case(NA, StopBasis("MID.GRIP.1", Basis.OPTIONAL, "openGripper"))
    )
    lad = ladder([PASSING, grip], always_optional={"openGripper"})
    assert all(r.certifiable for r in lad.rungs if r.level == "strict")


def test_the_runs_own_rung_is_its_summary():
    rules = [
        PASSING,
        rule("MID.GRIP.1", case(F, not_implemented("MID.GRIP.1", "openGripper"))),
        rule("MID.MOVE.3", case(P), case(W, case_id="d")),
        rule("MID.HOME.1", verdict=S, from_cases=False, no_case_yet=True),
    ]
    lad = ladder(rules)
    verdicts = {r.rule_id: r.verdict for r in rules}
    summary = summarise(
        verdicts,
        completed=True,
        level="strict",
        narrowed=False,
        quick=False,
        rules_without_case=["MID.HOME.1"],
    )
    own = rung(lad, "full")
    assert own.changed == {}
    assert own.certifiable == summary.certifiable
    assert list(own.not_certifiable_because) == summary.not_certifiable_because
    assert lacks(lad, "no-gripper") == {"no case": ("MID.HOME.1",)}


# -- levels -------------------------------------------------------------------------


def test_a_strict_fail_that_passes_leniently_is_unconfirmed_at_lenient():
    frame = rule("MID.FRAME.1", case(F, StopBasis("MID.FRAME.1", Basis.LENIENT)))
    lad = ladder([PASSING, frame])
    assert lacks(lad, "full") == {"fail": ("MID.FRAME.1",)}
    lenient = rung(lad, "full", "lenient")
    assert lacks(lad, "full", "lenient") == {"unconfirmed": ("MID.FRAME.1",)}
    assert lenient.changed == {"MID.FRAME.1": W}
    assert not lenient.holds and not lenient.certifiable
    assert any("--level lenient" in r for r in lenient.not_certifiable_because)


def test_a_lenient_runs_lenient_only_warning_fails_at_strict_a_vendor_warning_not():
    only = rule("MID.SPEED.1", case(W, StopBasis("MID.SPEED.1", Basis.LENIENT_ONLY)))
    vendor = rule("STATE.RESERVED", case(W), needs=())
    lad = ladder([PASSING, only, vendor], level="lenient")
    assert lacks(lad, "full") == {"fail": ("MID.SPEED.1",)}
    assert rung(lad, "full", "lenient").holds
    assert not rung(lad, "full", "lenient").certifiable  # only strict certifies
    lad = ladder([PASSING, vendor], level="lenient")
    assert rung(lad, "full").certifiable  # a warning of its own still certifies


# -- what else a certificate needs --------------------------------------------------


def test_a_quick_or_narrowed_run_certifies_no_rung_and_says_so_in_each():
    grip = rule("MID.GRIP.1", case(F, not_implemented("MID.GRIP.1", "openGripper")))
    lad = ladder([PASSING, grip], quick=True, narrowed=True)
    assert not any(r.holds for r in lad.rungs)
    no_gripper = rung(lad, "no-gripper")
    assert no_gripper.lacks == ()
    reasons = " ".join(no_gripper.not_certifiable_because)
    assert "--quick" in reasons and "--rules" in reasons
    assert lad.nearest.profile == "no-gripper"  # it lacks no rule
    assert lad.by_distance()[0] is lad.nearest


def test_a_case_left_out_for_an_opt_in_caps_the_rule_unless_its_finding_stands():
    waiting = rule(
        "COMMON.ALARM.1",
        case(P),
        case(S, left_out_for="--operator", case_id="d"),
        needs=(),
        verdict=S,
    )
    grip = rule(
        "MID.GRIP.1",
        case(F, not_implemented("MID.GRIP.1", "openGripper")),
        case(S, left_out_for="--allow-invalid-motions", case_id="d"),
    )
    lad = ladder([PASSING, waiting, grip])
    assert lacks(lad, "full") == {
        "needs --operator": ("COMMON.ALARM.1",),
        "fail": ("MID.GRIP.1",),
    }
    # Not applicable stands over the left-out case, as a fail does.
    assert lacks(lad, "no-gripper") == {"needs --operator": ("COMMON.ALARM.1",)}
    assert any(
        "needs --operator" in r for r in rung(lad, "no-gripper").not_certifiable_because
    )


def test_the_opt_in_line_is_the_summarys():
    rules = [PASSING]
    for i, option in enumerate(reversed(OPT_IN_OPTIONS)):
        rules.append(
            rule(
                f"COMMON.X.{i}",
                case(P),
                case(S, left_out_for=option, case_id="d"),
                needs=(),
                verdict=S,
            )
        )
    line = opt_in_line(dict.fromkeys(OPT_IN_OPTIONS, 1))
    assert line in rung(ladder(rules), "full").not_certifiable_because


def test_a_case_blocked_by_a_not_implemented_the_rung_allows_is_not_judged():
    def blocked(case_id="b"):
        return CaseEvidence(case_id, E, None, None, "setSpeedCartesian")

    alone = rule("MID.PTP.C.1", blocked())
    beside_na = rule(
        "MID.FRAME.1",
        case(F, not_implemented("MID.FRAME.1", "getBaseOffset")),
        blocked(),
    )
    beside_pass = rule("MID.LIN.1", case(P), blocked())
    lad = ladder([PASSING, alone, beside_na, beside_pass])
    assert lacks(lad, "full") == {
        "fail": ("MID.FRAME.1",),
        "error": ("MID.PTP.C.1", "MID.LIN.1"),
    }
    joint_only = rung(lad, "joint-only")
    # Not applicable stands over the blocked case, as over a case left out.
    assert joint_only.changed == {"MID.PTP.C.1": S, "MID.FRAME.1": NA, "MID.LIN.1": S}
    assert lacks(lad, "joint-only") == {"blocked": ("MID.PTP.C.1", "MID.LIN.1")}
    assert not joint_only.holds and not joint_only.conformant
    assert any("--profile joint-only" in r for r in joint_only.not_certifiable_because)


def test_shortest_lack_first():
    rules = [
        PASSING,
        rule("MID.A", case(F)),
        rule("MID.B", case(F)),
        rule("MID.C", case(E)),
    ]
    lad = ladder(rules)
    assert [lack.what for lack in rung(lad, "full").lacks] == ["error", "fail"]


# -- the Judge's notes ----------------------------------------------------------------


def judge(level="strict", optional=()):
    return Judge(
        rule_ids=("R.1", "R.2"), level=level, optional_operations=frozenset(optional)
    )


def test_the_judge_notes_a_fail_on_not_implemented_and_clears_it_at_the_next_stop():
    j = judge()
    with pytest.raises(CheckFailed):
        j.expect_code("R.1", FakeReply(NOT_IMPLEMENTED, op="goHome"), OK)
    assert StopBasis.of_case(j.notes, F) == not_implemented("R.1", "goHome")
    # Another example of a Hypothesis case stops for another reason.
    with pytest.raises(CheckFailed):
        j.expect_code("R.1", FakeReply(OK, op="goHome"), VALUE_ERR)
    assert StopBasis.of_case(j.notes, F) is None


def test_the_judge_notes_an_optional_not_implemented_and_a_lenient_alternative():
    j = judge(optional={"goHome"})
    with pytest.raises(NotApplicable):
        j.expect_code("R.1", FakeReply(NOT_IMPLEMENTED, op="goHome"), OK)
    assert StopBasis.of_case(j.notes, NA) == StopBasis("R.1", Basis.OPTIONAL, "goHome")
    j = judge()
    with pytest.raises(CheckFailed):
        j.lenient("R.2", False, True, "what", "strict", "actual", "the alternative")
    assert StopBasis.of_case(j.notes, F) == StopBasis("R.2", Basis.LENIENT)
    j = judge(level="lenient")
    j.lenient("R.2", False, True, "what", "strict", "actual", "the alternative")
    assert StopBasis.of_case(j.notes, W) == StopBasis("R.2", Basis.LENIENT_ONLY)
    with pytest.raises(CheckFailed):
        j.fail("R.1", "what", "expected", "actual")
    # A stop never clears what a warning rests on: the case went on after it.
    assert StopBasis.of_case(j.notes, W) == StopBasis("R.2", Basis.LENIENT_ONLY)
