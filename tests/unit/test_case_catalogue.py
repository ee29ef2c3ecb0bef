"""Cases and the rule catalogue agree: no case names an unknown id, and every
spec id of the sections the suite covers so far has at least one case."""

from __future__ import annotations

import importlib
import pkgutil

import conformance.cases
from conformance.spec.rules import base_rule_id, load_catalogue

# Sections whose every rule must have a case (4 joins when it lands).
COVERED_SECTIONS = ("1.1", "1.2", "2", "3.1", "3.2", "3.3", "3.4", "4")


def case_rules() -> dict[str, tuple[str, ...]]:
    found: dict[str, tuple[str, ...]] = {}
    for info in pkgutil.iter_modules(conformance.cases.__path__):
        if not info.name.startswith("test_"):
            continue
        module = importlib.import_module(f"conformance.cases.{info.name}")
        for name, value in vars(module).items():
            if not name.startswith("test_"):
                continue
            marks = list(getattr(value, "pytestmark", []))
            # A parametrized case may name each parameter's rules on it.
            for mark in list(marks):
                if mark.name == "parametrize":
                    for param in mark.args[1]:
                        marks.extend(getattr(param, "marks", ()))
            ids = [
                rule_id
                for mark in marks
                if mark.name == "rules"
                for rule_id in mark.args
            ]
            found[f"{info.name}::{name}"] = tuple(dict.fromkeys(ids))
    return found


def test_every_case_names_rules_the_catalogue_has():
    cases = case_rules()
    assert cases
    for case, ids in cases.items():
        assert ids, f"{case} names no rule"
        for rule_id in ids:
            base_rule_id(rule_id)  # KeyError names an unknown id


def test_every_rule_of_the_covered_sections_has_a_case():
    covered = {base_rule_id(r) for ids in case_rules().values() for r in ids}
    missing = [
        rule.id
        for rule in load_catalogue().rules
        if rule.section in COVERED_SECTIONS and rule.id not in covered
    ]
    assert not missing, f"rules without a case: {missing}"
