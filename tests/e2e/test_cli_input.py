"""The command line a CI job can trust (issue 17, items 1, 2, 4, 5 and 10).

Bad input is refused before anything starts, in one line that starts
``jara-conform <command>:``, with exit 2: an empty value (an unset variable)
never falls back to the bundled reference, a selection that leaves no rule is
never run, a report directory that cannot be written is found before the arm
moves, a number out of range never reaches pytest. A run of the bundled
reference says so in the terminal, report.json and report.html. Every
command's ``--help`` says what it does, its exit status and examples.

Every test runs ``python -m conformance.cli`` as a process. Most need no arm:
they are refused before anything starts. The few that run, run the bundled
reference narrowly (``--rules COMMON.INFO.1 --quick``); a target that must be
unreachable is a free loopback port nobody listens on.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO_ROOT, TIMEOUT_SCALE

# A refused run ends before anything starts (the parser, a file read); a
# narrow run of the bundled reference takes seconds. Both are bounded here.
REFUSED_TIMEOUT_S = 60.0 * TIMEOUT_SCALE
RUN_TIMEOUT_S = 240.0 * TIMEOUT_SCALE
NARROW = ("--rules", "COMMON.INFO.1", "--quick", "--seed", "1")
COMMANDS = (
    "run",
    "discover",
    "list",
    "report",
    "compare",
    "fleet",
    "verify-package",
    "proxy",
    "verify",
)


def jara_conform(*args: str, timeout_s: float = RUN_TIMEOUT_S):
    return subprocess.run(
        [sys.executable, "-m", "conformance.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=REPO_ROOT,
        stdin=subprocess.DEVNULL,
    )


def refused(command: str, *args: str) -> str:
    """Run ``jara-conform COMMAND ARGS``; it must refuse in one line that
    starts ``jara-conform COMMAND:``, exit 2, and start nothing."""
    done = jara_conform(command, *args, timeout_s=REFUSED_TIMEOUT_S)
    output = done.stdout + done.stderr
    assert done.returncode == 2, output
    assert "Traceback" not in output and "INTERNALERROR" not in output, output
    assert done.stdout.strip() == "", output  # nothing started, nothing said
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert lines[0].startswith(f"jara-conform {command}: "), lines[0]
    return lines[0]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def report_of(folder: Path) -> dict:
    return json.loads((folder / "report.json").read_text(encoding="utf-8"))


# -- item 1: an empty value is refused; the bundled reference is said ---------


@pytest.mark.parametrize(
    "option",
    [
        "--common",
        "--target-file",
        "--naming",
        "--rtc",
        "--rules",
        "--exclude-rules",
        "--profile",
        "--expect",
        "--urdf",
        "--report-dir",
    ],
)
@pytest.mark.parametrize("empty", ["", "  "])
def test_an_empty_value_is_refused_and_never_tests_the_bundled_reference(
    option, empty, tmp_path
):
    """`run --common "$ARM_IOR" --yes` with the variable unset once certified
    the bundled reference (exit 0)."""
    folder = tmp_path / "reports"
    args = [f"{option}={empty}", "--yes", *NARROW]
    if option != "--report-dir":
        args += ["--report-dir", str(folder)]
    line = refused("run", *args)
    assert option in line and "empty" in line, line
    assert not folder.exists()


def test_an_empty_middle_is_refused_too(tmp_path):
    ref = f"corbaloc::127.0.0.1:{free_port()}/JARA_ARM_Common"
    folder = tmp_path / "reports"
    line = refused(
        "run", "--common", ref, "--middle=", "--report-dir", str(folder), "--yes"
    )
    assert "--middle" in line and "empty" in line, line
    assert not folder.exists()


def test_without_a_target_option_the_bundled_reference_is_said_everywhere(tmp_path):
    done = jara_conform("run", *NARROW, "--report-dir", str(tmp_path))
    assert done.returncode == 0, done.stdout + done.stderr
    said = [line for line in done.stdout.splitlines() if "bundled reference" in line]
    assert any("no target option was given" in line for line in said), done.stdout
    report = report_of(tmp_path)
    assert report["target"]["bundled_reference"] is True
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert 'id="bundled-reference">the bundled reference arm</strong>' in html


def test_a_target_given_is_not_called_the_bundled_reference(tmp_path):
    ref = f"corbaloc::127.0.0.1:{free_port()}/JARA_ARM_Common"
    done = jara_conform("run", "--common", ref, "--report-dir", str(tmp_path))
    assert done.returncode == 2, done.stdout + done.stderr
    assert "bundled reference" not in done.stdout + done.stderr
    report = report_of(tmp_path)
    assert report["target"]["bundled_reference"] is False
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert 'id="bundled-reference"' not in html


# -- item 2: a selection that leaves nothing to judge -----------------------------


@pytest.mark.parametrize(
    "selection",
    [
        ("--exclude-rules", "*"),
        ("--rules", "COMMON.INFO.*", "--exclude-rules", "COMMON.*"),
        ("--rules", "MID.FLOW.*", "--exclude-rules", "MID.FLOW.1,MID.FLOW.*"),
    ],
)
def test_a_selection_that_leaves_no_rule_is_refused_before_anything(
    selection, tmp_path
):
    """`run --exclude-rules '*'` once printed `74 skipped`, `conformant: yes`."""
    folder = tmp_path / "reports"
    line = refused("run", *selection, "--report-dir", str(folder))
    assert "no rule is left to judge" in line, line
    assert not folder.exists()
    assert "no rule is left" in refused("list", *selection)


# -- item 4: the report directory ----------------------------------------------


def _report_dirs(tmp_path: Path) -> dict[str, Path]:
    a_file = tmp_path / "a-file"
    a_file.write_text("not a directory\n", encoding="utf-8")
    return {
        "under /proc": Path("/proc/nope/x"),
        "an existing file": a_file,
        "under a file": a_file / "sub",
        "a directory nobody can write": Path("/proc/self"),
    }


@pytest.mark.parametrize(
    "kind",
    ["under /proc", "an existing file", "under a file", "a directory nobody can write"],
)
def test_a_report_dir_that_cannot_be_written_is_refused_before_the_first_call(
    kind, tmp_path
):
    """`--report-dir /proc/nope/x` once ran the whole suite, then died with
    chained tracebacks and exit 1."""
    folder = _report_dirs(tmp_path)[kind]
    line = refused("run", *NARROW, "--report-dir", str(folder))
    assert f"--report-dir {folder}" in line, line


def test_a_report_dir_refused_for_another_reason_is_not_left_behind(tmp_path):
    folder = tmp_path / "new" / "reports"
    refused("run", "--middle", "corbaloc::x", "--report-dir", str(folder))
    assert not (tmp_path / "new").exists()


def test_a_report_that_cannot_be_written_at_the_end_is_exit_2_naming_what_was(
    tmp_path,
):
    """report.html cannot be written (a directory stands in its way): exit 2
    in one line that names it and lists the files that were written."""
    (tmp_path / "report.html").mkdir()
    done = jara_conform("run", *NARROW, "--report-dir", str(tmp_path))
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stdout + done.stderr
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, done.stderr
    line = lines[0]
    assert line.startswith("jara-conform run: could not write the reports"), line
    assert "report.html" in line.split("; written:")[0], line
    written = line.split("; written: ")[1].split(", ")
    assert set(written) == {"report.json", "junit.xml", "trace.mcap"}, line
    assert report_of(tmp_path)["summary"]["conformant"] is True


# -- item 5: numbers -------------------------------------------------------------


@pytest.mark.parametrize(
    ("option", "value"),
    [
        ("--timeout-scale", "nan"),
        ("--timeout-scale", "inf"),
        ("--timeout-scale", "1e308"),
        ("--timeout-scale", "0"),
        ("--timeout-scale", "-2"),
        ("--timeout-scale", "fast"),
        ("--seed", "-1"),
        ("--seed", "1.5"),
        ("--seed", str(2**64)),
    ],
)
def test_a_number_out_of_range_is_refused_when_parsed(option, value, tmp_path):
    """`--timeout-scale nan` once printed a pytest INTERNALERROR traceback
    after the reference had started."""
    folder = tmp_path / "reports"
    line = refused(
        "run", "--rules", "COMMON.INFO.1", "--quick", f"{option}={value}",
        "--report-dir", str(folder),
    )  # fmt: skip
    assert option in line and repr(value) in line, line
    assert not folder.exists()


@pytest.mark.parametrize(
    ("command", "args"),
    [
        ("discover", ("--naming", "127.0.0.1:1", "--timeout-scale", "nan")),
        ("proxy", ("--common", "corbaloc::x", "--timeout-scale", "inf")),
        ("proxy", ("--common", "corbaloc::x", "--port", "70000")),
        ("verify", ("trace.mcap", "--timeout-scale", "1e308")),
        ("fleet", ("FLEET.toml", "-n", "-1")),
    ],
)
def test_every_numeric_option_of_every_command_is_checked(command, args):
    line = refused(command, *args)
    assert args[-2] in line, line


# -- item 10: help, the command in every error, a BOM ----------------------------


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_help_says_what_it_does_its_exit_status_and_examples(command):
    done = jara_conform(command, "--help", timeout_s=REFUSED_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    text = done.stdout
    usage, _, rest = text.partition("\n\n")
    assert usage.startswith(f"usage: jara-conform {command}")
    description = rest.split("\n\n")[0]
    assert len(description.split()) >= 8, text  # a sentence, not a title
    assert "\nexit status:\n" in text, text
    exits = text.split("\nexit status:\n")[1].split("\n\n")[0]
    codes = [line.split()[0] for line in exits.splitlines() if line[:3].strip()]
    assert "0" in codes and "2" in codes, exits
    examples = text.split("\nexamples:\n")[1].splitlines()
    assert any(line.strip().startswith(f"jara-conform {command}") for line in examples)


def test_the_options_said_to_lack_help_have_it():
    run_help = jara_conform("run", "--help", timeout_s=REFUSED_TIMEOUT_S).stdout
    level = run_help.split("--level {strict,lenient}\n", 1)[1].split("\n  -")[0]
    assert "level judged at" in level, level
    proxy_help = jara_conform("proxy", "--help", timeout_s=REFUSED_TIMEOUT_S).stdout
    common = proxy_help.split("  --common REF", 1)[1].split("\n  --")[0]
    assert "Common object" in common, common


@pytest.mark.parametrize(
    ("command", "args"),
    [
        ("run", ("--bogus",)),
        ("run", ("--middle", "corbaloc::x")),
        ("run", ("--level", "sloppy")),
        ("list", ("--rules", "NO.SUCH.*")),
        ("list", ("extra",)),
        ("discover", ()),
        ("discover", ("--naming", "127.0.0.1:1", "--timeout-scale", "0")),
        ("compare", ("only-one",)),
        ("report", ("/no/such/run",)),
        ("fleet", ("/no/such/fleet.toml",)),
        ("verify-package", ("/no/such/package.tar.gz",)),
        ("proxy", ()),
        ("verify", ("/no/such/trace.mcap",)),
    ],
)
def test_every_error_line_names_its_command(command, args):
    refused(command, *args)


def _bom_file(path: Path, text: str) -> Path:
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    return path


def test_a_target_file_with_a_byte_order_mark_is_read(tmp_path):
    """An editor on Windows saves `common: REF` with a BOM: it must be read as
    it reads (here the reference is a port nobody listens on: the run tries it)."""
    ref = f"corbaloc::127.0.0.1:{free_port()}/JARA_ARM_Common"
    target = _bom_file(tmp_path / "target.txt", f"common: {ref}\n")
    folder = tmp_path / "reports"
    done = jara_conform(
        "run", "--target-file", str(target), "--report-dir", str(folder)
    )
    assert done.returncode == 2, done.stdout + done.stderr
    assert "expected 'common: REF'" not in done.stderr, done.stderr
    assert report_of(folder)["target"]["common"] == ref


def test_a_reference_file_with_a_byte_order_mark_is_read(tmp_path):
    ref = f"corbaloc::127.0.0.1:{free_port()}/JARA_ARM_Common"
    ior = _bom_file(tmp_path / "common.ior", ref + "\n")
    folder = tmp_path / "reports"
    done = jara_conform("run", "--common", f"file:{ior}", "--report-dir", str(folder))
    assert done.returncode == 2, done.stdout + done.stderr
    assert "does not hold" not in done.stderr, done.stderr
    assert report_of(folder)["target"]["common"] == ref


def test_a_reader_that_goes_away_gets_no_traceback() -> None:
    """``jara-conform list | head -1``: the reader closes the pipe after one
    line; the command ends quietly (exit 0), nothing on stderr."""
    process = subprocess.Popen(
        [sys.executable, "-m", "conformance.cli", "list"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert process.stdout is not None and process.stdout.readline()
        process.stdout.close()
        _out, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 0, err
    assert "Traceback" not in err and "BrokenPipeError" not in err, err
