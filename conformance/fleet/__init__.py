"""Fleet runs: many targets' suites at once on pytest-xdist workers.

``config`` reads FLEET.toml, ``xdist_jobs`` turns each target into one
xdist-scheduled job, ``runner`` is the ``jara-conform fleet`` command and
``report`` writes the fleet's matrix, JUnit and JSON summary.
"""
