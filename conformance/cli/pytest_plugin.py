"""The pytest entry point (``pytest11``): the suite's plugin and the report
layer's, together.

The suite (:mod:`conformance.suite.plugin`) runs the cases and announces the
run through its hooks; the report layer (:mod:`conformance.report.live`)
answers them. Neither knows the other; this module, part of the face, puts
them in one pytest run. Both stay inert unless a run is asked for
(``--jara-common`` or ``--jara-list``).
"""

pytest_plugins = ("conformance.suite.plugin", "conformance.report.live")
