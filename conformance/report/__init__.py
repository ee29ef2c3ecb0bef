"""The report writers: one module per format, all fed from the same results.

Writers never call the arm and never write into the run's session: they read
the session (options, ManipInfo, the recorded calls) and the per-rule results.
During a run, :mod:`.live` (a pytest plugin answering the suite's hooks) opens
the trace, prints each case and writes every report at the end; the other
modules are the formats (:mod:`.json_report`, :mod:`.junit`, :mod:`.html` with
:mod:`.plots`, :mod:`.mcap_trace`), the terminal summary (:mod:`.terminal`),
the causes of blocked rules (:mod:`.blocked`), rerun commands (:mod:`.rerun`),
known deviations (:mod:`.expectations`), and the commands that work on reports
after a run (:mod:`.rebuild`, :mod:`.compare`, :mod:`.package`).

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`, :mod:`conformance.suite` (to read a run) and
:mod:`conformance.verifier` (to read a verifier's verdicts).
Start reading at :mod:`.live`.
"""

from __future__ import annotations

REPORT_JSON = "report.json"
JUNIT_XML = "junit.xml"
REPORT_HTML = "report.html"
TRACE_MCAP = "trace.mcap"
