"""The suite: running the cases against one arm and collecting their verdicts.

Owns the pytest plugin (:mod:`.plugin`: options, fixtures, collecting each
case's verdicts), the run's :class:`.session.Session`, what a case needs of
the arm and what blocked it (:mod:`.preconditions`), the known-state reset
(:mod:`.arm_state`; its joint steps kept inside the Cartesian soft-limit
box, :mod:`.cartesian_fit`), a case's verdicts from how it ended
(:mod:`.case_verdicts`), watching the arm move (sampling it, :mod:`.sampling`;
the link and the motion tolerances it widens, :mod:`.link_timing`; path
geometry, :mod:`.geometry`; estimates of when and how fast,
:mod:`.estimators`; the checks judged from the samples,
:mod:`.motion_checks`), the shared checks
every case judges with (:mod:`.checks`), the per-rule results
(:mod:`.results`), the dry run (:mod:`.dry_run`), starting the bundled
reference as a process of its own (:mod:`.reference_process`) and what the
suite says to and asks of the person at the arm (:mod:`.console`).

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`. Never the verifier, the report writers or the
cases: writers are told of the run through the hooks of :mod:`.hooks`.
Start reading at :mod:`.plugin`.
"""
