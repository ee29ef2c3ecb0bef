"""The command line that reruns a rule of a run exactly: same target, seed,
level, profile and timeout scale.

The terminal prints one per failure; report.json keeps the run's template,
with :data:`RULE_PLACEHOLDER` where the rule id goes.
"""

from __future__ import annotations

import shlex

from conformance.suite.session import Session

# Stands for the rule id in "rerun_template" (safe in a shell word as it is).
RULE_PLACEHOLDER = "RULE_ID"


def rerun_command(run: Session, rule_id: str) -> str:
    options = run.options
    args = ["jara-conform", "run", *options.target_args, "--rules", rule_id]
    args += ["--seed", str(options.seed)]
    if options.level != "strict":
        args += ["--level", options.level]
    profile = options.profile
    if profile is not None and profile.name != "full":
        built_in = profile.source == "built-in"
        args += ["--profile", profile.name if built_in else profile.source]
    if options.timeout_scale != 1.0:
        args += ["--timeout-scale", str(options.timeout_scale)]
    return shlex.join(args)
