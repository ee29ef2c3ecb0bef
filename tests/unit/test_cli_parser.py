"""The parser of ``jara-conform``: every option of every command has help
text, and its numeric and naming options are checked when parsed."""

from __future__ import annotations

import argparse

import pytest

from conformance.cli import build_parser


def _commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return {k: v for k, v in action.choices.items() if k != "serve"}
    raise AssertionError("no subcommands")


@pytest.mark.parametrize("name", sorted(_commands()))
def test_every_option_and_argument_has_help_text(name: str) -> None:
    command = _commands()[name]
    assert command.description and command.epilog
    lacking = [
        "/".join(action.option_strings) or action.dest
        for action in command._actions
        if not (action.help and action.help.strip())
    ]
    assert not lacking, f"jara-conform {name}: no help for {lacking}"


@pytest.mark.parametrize(
    ("argv", "dest", "value"),
    [
        (["run", "--timeout-scale", "2.5"], "timeout_scale", 2.5),
        (["run", "--timeout-scale", "0.1"], "timeout_scale", 0.1),
        (["run", "--timeout-scale", "100"], "timeout_scale", 100.0),
        (["run", "--seed", "0"], "seed", 0),
        (["run", "--seed", str(2**32 - 1)], "seed", 2**32 - 1),
        (["run", "--rules", "COMMON.*,MID.FLOW.3"], "rules", "COMMON.*,MID.FLOW.3"),
        (["run"], "rules", None),
        (["run"], "reference_model", "six_axis"),
        (["fleet", "F.toml", "-n", "0"], "numprocesses", 0),
        (["proxy", "--common", "corbaloc::x", "--port", "65535"], "port", 65535),
    ],
)
def test_values_in_range_are_taken(argv, dest, value) -> None:
    assert getattr(build_parser().parse_args(argv), dest) == value


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--timeout-scale", "0.09"],
        ["run", "--timeout-scale", "100.5"],
        ["run", "--timeout-scale", "-inf"],
        ["run", "--seed", str(2**32)],
        ["run", "--seed", "0x10"],
        ["run", "--reference-model", ""],
        ["run", "--rules", ","],
        ["fleet", "F.toml", "-n", "257"],
        ["fleet", "F.toml", "--tx", ""],
        ["proxy", "--common", " "],
        ["compare", "", "b"],
    ],
)
def test_values_out_of_range_or_empty_are_refused(argv, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(argv)
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"jara-conform {argv[0]}: argument "), err
    assert len(err.splitlines()) == 1, err
