"""The suite's own pytest hooks: how the layers above hear of a run.

The suite never calls a report writer (the writers sit above it). It tells
whoever listens what happened, through these hooks, and the report layer's
pytest plugin (:mod:`conformance.report.live`) answers them: it opens the
trace, prints each case's line, and writes the reports at the end. Every hook
gets the pytest ``config`` (listeners keep their own state in its stash, never
in the :class:`~conformance.suite.session.Session`) and the run, which they
only read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from conformance.spec.verdicts import Summary
    from conformance.suite.results import RuleResult
    from conformance.suite.session import CaseResult, Session

hookspec = pytest.hookspec


@hookspec
def pytest_jara_run_configured(config: pytest.Config, run: Session) -> None:
    """The run's options are known; nothing has been called yet. A listener
    that finds its own input bad raises ``pytest.UsageError``."""


@hookspec
def pytest_jara_run_started(config: pytest.Config, run: Session) -> None:
    """The first call to the arm is about to be made."""


@hookspec
def pytest_jara_target_known(config: pytest.Config, run: Session) -> None:
    """The target answered and its ManipInfo is in ``run.manip_info``."""


@hookspec
def pytest_jara_case_finished(
    config: pytest.Config, run: Session, result: CaseResult
) -> None:
    """One case ended with the verdicts in ``result``."""


@hookspec
def pytest_jara_run_finished(
    config: pytest.Config,
    run: Session,
    table: list[RuleResult],
    summary: Summary,
) -> None:
    """Every rule has its verdict; the run is over (completed or not)."""


@hookspec
def pytest_jara_target_ready(config: pytest.Config, run: Session) -> None:
    """The target answered and motion was confirmed (or needs no confirming):
    the run goes on to its cases. Not called when the run cannot start."""


@hookspec
def pytest_jara_case_started(
    config: pytest.Config,
    run: Session,
    case_id: str,
    nodeid: str,
    rule_ids: tuple[str, ...],
    number: int,
    total: int,
) -> None:
    """Case ``number`` of the run's ``total`` is about to run (its setup)."""
