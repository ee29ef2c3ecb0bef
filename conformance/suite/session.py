"""One run of the suite: its options, the live target, and what the cases found.

The pytest plugin builds one :class:`Session` per run and is the only one that
writes into it: the fixtures hand its clients to the cases, the cases' results
are collected into it. The report writers read it (through the hooks of
:mod:`conformance.suite.hooks`) and keep their own state elsewhere. Nothing
here judges a rule.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from conformance.link.client import ArmClient
from conformance.link.records import Recorder
from conformance.link.target import Target
from conformance.spec.profile import Profile
from conformance.spec.rules import Catalogue
from conformance.spec.tolerances import Timing
from conformance.spec.verdicts import Summary, Verdict
from conformance.spec.vocabulary import BROKEN_LINK, GRIPPER_OPERATIONS
from conformance.suite.arm_state import ArmState
from conformance.suite.preconditions import Blocker

if TYPE_CHECKING:  # types only: the plugin imports this module in every pytest run
    from conformance.link.envelope import EnvelopeGuard
    from conformance.openrtm.data_ports import DataPorts
    from conformance.suite.link_timing import LinkStats


@dataclass
class RunOptions:
    """What the user asked for (from the command line or pytest options)."""

    common_ref: str
    middle_ref: str | None
    level: str = "strict"
    profile: Profile | None = None
    include: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    seed: int = 0
    seed_given: bool = False
    quick: bool = False
    timeout_scale: float = 1.0
    report_dir: Path | None = None
    operator: bool = False
    # How a person addresses this target again, for the rerun commands.
    target_args: tuple[str, ...] = ()
    # Known deviations (run --expect) and the certification package (--package).
    expect_file: Path | None = None
    package: bool = False
    # The arm's own model (--urdf): Cartesian feedback checked against its FK.
    urdf: Path | None = None
    # Safety on a real arm (conformance/link/envelope.py): the target is the
    # bundled reference `run` started itself; motions confirmed (--yes); the
    # cases that send invalid motion arguments opted in.
    bundled_reference: bool = False
    assume_yes: bool = False
    allow_invalid_motions: bool = False
    # A servo-level component's data ports (stringified RTC::PortService), or
    # why the target has none.
    command_port_ref: str | None = None
    feedback_port_ref: str | None = None
    no_data_ports_reason: str | None = None

    @property
    def narrowed(self) -> bool:
        return bool(self.include or self.exclude)


@dataclass
class CaseResult:
    """One case's verdict on each rule it names."""

    case_id: str
    nodeid: str
    rule_ids: tuple[str, ...]
    outcomes: dict[str, tuple[Verdict, str]]
    duration_s: float
    operations: list[str]
    notes: list[str] = field(default_factory=list)
    # Seconds in each of pytest's phases: "setup" (the known-state reset),
    # "call" (the case) and "teardown" (the arm put back).
    phases_s: dict[str, float] = field(default_factory=dict)
    # The rules left in error because what they rest on could not be had,
    # and what blocked each (conformance/suite/preconditions.py).
    blocked_by: dict[str, Blocker] = field(default_factory=dict)


@dataclass
class Session:
    options: RunOptions
    catalogue: Catalogue
    recorder: Recorder
    deadline_s: float
    target: Target | None = None
    common: ArmClient | None = None
    middle: ArmClient | None = None
    manip_info: dict | None = None
    started_wall: str = field(
        default_factory=lambda: datetime.now(timezone.utc).isoformat(timespec="seconds")
    )
    t0: float = field(default_factory=time.monotonic)
    results: list[CaseResult] = field(default_factory=list)
    # Rule ids some collected case names (before any deselection).
    rules_with_cases: set[str] = field(default_factory=set)
    # Rule ids the user's selection keeps.
    selected_rules: set[str] = field(default_factory=set)
    # Filled in once the target answers (see opening.open_arm): the JARA_ARM
    # stubs module, the run's timing and the known-state keeper.
    jara: ModuleType | None = None
    timing: Timing | None = None
    arm: ArmState | None = None
    summary: Summary | None = None
    completed: bool = True
    abort_reason: str | None = None
    target_dead: bool = False
    # Round trips and sampling jitter measured at the start.
    link: LinkStats | None = None
    # A servo-level component's data ports, or why there are none (their
    # rules are then not_applicable) or why they cannot be used (an error of
    # their cases).
    data_ports: DataPorts | None = None
    data_ports_absent: str = "the target has no data ports"
    data_ports_error: str = ""
    # The motion envelope every call passes (conformance/link/envelope.py).
    guard: EnvelopeGuard | None = None
    # Ctrl-C or SIGTERM arrived (the arm was sent stop at once).
    interrupted: bool = False

    @property
    def profile(self) -> Profile:
        assert self.options.profile is not None
        return self.options.profile

    def elapsed_s(self) -> float:
        return time.monotonic() - self.t0

    @property
    def invalid_motions_allowed(self) -> bool:
        """Whether cases marked ``invalid_motion`` may send what they are
        marked for: to the bundled reference, or with --allow-invalid-motions."""
        return self.options.bundled_reference or self.options.allow_invalid_motions

    def optional_operations(self) -> frozenset[str]:
        """Operations whose NOT_IMPLEMENTED makes their rules not applicable."""
        ops = set(self.profile.optional_operations)
        if self.manip_info is not None and not self.manip_info.get("isGripper"):
            # Spec section 5: an arm without a gripper may answer
            # NOT_IMPLEMENTED to the gripper operations.
            ops |= set(GRIPPER_OPERATIONS)
        return frozenset(ops)

    def link_broken(self, case_id: str) -> bool:
        """Whether the case's calls show the target gone (not just slow)."""
        return any(
            getattr(record, "reply_class", None) in BROKEN_LINK
            for record in self.recorder.of_case(case_id)
        )
