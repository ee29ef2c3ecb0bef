"""The rule catalogue against the spec and the IDL it is written from."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from conformance.spec import rules
from conformance.spec.rules import base_rule_id, load_catalogue
from conformance.spec.vocabulary import (
    ALL_OPERATIONS,
    COMMON_OPERATIONS,
    MIDDLE_OPERATIONS,
    MOTION_OPERATIONS,
)

REPO = Path(__file__).resolve().parents[2]
SPEC = REPO.parent / "shared/spec/interface.md"
IDL_DIR = REPO / "idl"
RULE_ID = re.compile(r"`((?:RET|STATE|COMMON|MID|PORT)\.[A-Z0-9.]*[A-Z0-9])`")
# Where the spec defines a rule, its id is followed by ":", " |" or " (";
# elsewhere ("see `X`.", "as `X`/`.2`") it is only referred to.
DEFINITION = re.compile(
    r"`((?:RET|STATE|COMMON|MID|PORT)\.[A-Z0-9.]*[A-Z0-9])`(?=:| \||\s\()"
)
HEADING = re.compile(r"^#{2,3} (\d+(?:\.\d+)?)\.? ")


def spec_text() -> str:
    if not SPEC.is_file():
        pytest.skip(f"the spec is not beside the repository ({SPEC})")
    return SPEC.read_text(encoding="utf-8")


def spec_definitions() -> list[tuple[str, str]]:
    """(id, section) in the order the spec defines them."""
    section = None
    seen: dict[str, str] = {}
    for line in spec_text().splitlines():
        heading = HEADING.match(line)
        if heading:
            section = heading.group(1)
            continue
        if section is None:
            continue  # the introduction only names ids as examples
        for rule_id in DEFINITION.findall(line):
            seen.setdefault(rule_id, section)
    return list(seen.items())


def idl_operations(name: str) -> list[str]:
    text = (IDL_DIR / f"ManipulatorCommonInterface_{name}.idl").read_text()
    body = text[text.index("interface ManipulatorCommonInterface_") :]
    return re.findall(r"RETURN_ID\s+(\w+)\s*\(", body)


def test_catalogue_holds_every_spec_id_and_nothing_else() -> None:
    mentioned = set(RULE_ID.findall(spec_text()))
    assert set(load_catalogue().ids()) == mentioned


def test_catalogue_is_in_spec_order_with_the_spec_sections() -> None:
    definitions = spec_definitions()
    assert {rule_id for rule_id, _ in definitions} == set(load_catalogue().ids())
    assert [(r.id, r.section) for r in load_catalogue().rules] == definitions


def test_operations_match_the_idl() -> None:
    assert list(COMMON_OPERATIONS) == idl_operations("Common")
    assert list(MIDDLE_OPERATIONS) == idl_operations("Middle")
    assert len(ALL_OPERATIONS) == 44 == len(set(ALL_OPERATIONS))


def test_every_rule_is_complete_and_names_idl_operations() -> None:
    for rule in load_catalogue().rules:
        assert rule.title and rule.sentence, rule.id
        assert rule.operations, rule.id
        assert set(rule.operations) <= set(ALL_OPERATIONS), rule.id
        assert rule.origin in ("original", "ruling"), rule.id
        assert set(rule.needs) <= set(rules.NEEDS), rule.id
        if rule.id.startswith("MID."):
            assert "middle" in rule.needs, rule.id
        if rule.id.startswith("PORT."):
            assert "data_ports" in rule.needs, rule.id


def test_rulings_are_the_rules_the_spec_says() -> None:
    catalogue = load_catalogue()
    for rule_id in ("STATE.MOVING", "COMMON.LIMIT.5", "COMMON.ALARM.3", "MID.PTP.C.2"):
        assert catalogue.get(rule_id).origin == "ruling"
        assert catalogue.get(rule_id).lenient
    assert catalogue.get("RET.1").origin == "original"
    assert not catalogue.get("RET.1").lenient


def test_rules_about_every_motion_command_list_them_all() -> None:
    catalogue = load_catalogue()
    for rule_id in ("MID.MOVE.1", "MID.MOVE.2", "MID.MOVE.8", "COMMON.SERVO.3"):
        assert set(MOTION_OPERATIONS) <= set(catalogue.get(rule_id).operations)
    assert set(catalogue.get("RET.1").operations) == set(ALL_OPERATIONS)


def test_get_and_contains() -> None:
    catalogue = load_catalogue()
    assert catalogue.get("MID.FLOW.3").section == "3.3"
    assert "MID.FLOW.3" in catalogue
    assert "MID.FLOW.9" not in catalogue
    with pytest.raises(KeyError, match="unknown rule id 'MID.FLOW.9'"):
        catalogue.get("MID.FLOW.9")


def test_select_globs_compose() -> None:
    catalogue = load_catalogue()
    assert len(catalogue.select()) == len(catalogue.rules)
    flow = [r.id for r in catalogue.select(["MID.FLOW.*"])]
    assert flow == ["MID.FLOW.1", "MID.FLOW.2", "MID.FLOW.3"]
    assert [r.id for r in catalogue.select(["MID.FLOW.*"], ["MID.FLOW.2"])] == [
        "MID.FLOW.1",
        "MID.FLOW.3",
    ]
    both = catalogue.select(["RET.*", "STATE.SERVO"])
    assert [r.id for r in both] == ["RET.1", "RET.2", "RET.3", "STATE.SERVO"]
    without_mid = catalogue.select(exclude=["MID.*"])
    assert without_mid and not any(r.id.startswith("MID.") for r in without_mid)
    assert catalogue.select(["MID.FLOW.*"], ["MID.*"]) == []


def test_select_refuses_an_include_glob_that_matches_nothing() -> None:
    with pytest.raises(ValueError, match="'MID.FLOW.9'"):
        load_catalogue().select(["MID.FLOW.*", "MID.FLOW.9"])
    # Globs are case-sensitive, as the ids are.
    with pytest.raises(ValueError):
        load_catalogue().select(["mid.flow.*"])


def test_rules_for_operation() -> None:
    ids = [r.id for r in load_catalogue().rules_for_operation("pause")]
    assert {"MID.FLOW.1", "STATE.PAUSE", "RET.1"} <= set(ids)
    assert "COMMON.INFO.1" not in ids
    with pytest.raises(KeyError):
        load_catalogue().rules_for_operation("getFeedbackPosdoint")


def test_base_rule_id() -> None:
    assert base_rule_id("MID.SPEED.2") == "MID.SPEED.2"
    assert base_rule_id("MID.SPEED.2.joint") == "MID.SPEED.2"
    assert base_rule_id("MID.PTP.J.1.rel.nan") == "MID.PTP.J.1"
    assert base_rule_id("STATE.RESERVED.bit5") == "STATE.RESERVED"
    for bad in ("MID.SPEED", "MID.SPEED.9.joint", "NOPE", ""):
        with pytest.raises(KeyError):
            base_rule_id(bad)


def test_a_subject_beyond_the_rules_operations_is_refused() -> None:
    data = {
        "rule": [
            {
                "id": "RET.1",
                "section": "1.1",
                "title": "t",
                "sentence": "s",
                "operations": ["getState"],
                "subject": ["servoON"],
                "origin": "original",
                "lenient": [],
                "needs": [],
            }
        ]
    }
    with pytest.raises(rules.CatalogueError, match="subject names operations"):
        rules._parse(data)
