"""The command line that reruns rules of a run exactly: the same target, and
every option that decides which examples are drawn and how they are judged.

Kept: ``--seed``, ``--level``, ``--profile``, ``--timeout-scale``, ``--quick``
(it changes the examples a seed draws), ``--urdf`` (it changes what is
checked), and the opt-ins ``--yes``, ``--allow-invalid-motions`` and
``--operator`` (without them a rerun would refuse to start, or leave the very
case out). Left out: ``--report-dir`` (a rerun writes a report of its own),
``--expect`` and ``--package`` (they judge or pack the whole run).

The target is named as the run's own report directory keeps it: ``--target-file
DIR/target.txt`` (``jara-conform run`` writes that file for a target given by
address), never by whole IORs; a run of the bundled reference keeps
``--reference-model`` / ``--reference-fault``, a component found by name its
``--rtc`` path.

The terminal prints one per failure and one for all the failures at once;
report.json keeps the run's template, with :data:`RULE_PLACEHOLDER` where the
rule ids go.
"""

from __future__ import annotations

import shlex
from collections.abc import Iterable

from conformance.suite.session import Session

# Stands for the rule id in "rerun_template" (safe in a shell word as it is).
RULE_PLACEHOLDER = "RULE_ID"


def rerun_args(run: Session, rules: str) -> list[str]:
    """The rerun command's words, ``rules`` the value of its ``--rules``."""
    options = run.options
    args = ["jara-conform", "run", *options.target_args, "--rules", rules]
    args += ["--seed", str(options.seed)]
    if options.level != "strict":
        args += ["--level", options.level]
    profile = options.profile
    if profile is not None and profile.name != "full":
        built_in = profile.source == "built-in"
        args += ["--profile", profile.name if built_in else profile.source]
    if options.timeout_scale != 1.0:
        args += ["--timeout-scale", str(options.timeout_scale)]
    if options.quick:
        args.append("--quick")
    if options.urdf is not None:
        args += ["--urdf", str(options.urdf)]
    if options.assume_yes:
        args.append("--yes")
    if options.allow_invalid_motions:
        args.append("--allow-invalid-motions")
    if options.operator:
        args.append("--operator")
    return args


def rerun_command(run: Session, rule_id: str) -> str:
    """The shell command that reruns ``rule_id`` (or a comma-separated list)."""
    return shlex.join(rerun_args(run, rule_id))


def rerun_all_command(run: Session, rule_ids: Iterable[str]) -> str:
    """One command that reruns every rule of ``rule_ids`` at once."""
    return rerun_command(run, ",".join(dict.fromkeys(rule_ids)))
