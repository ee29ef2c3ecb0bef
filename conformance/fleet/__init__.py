"""Fleet runs: many targets' suites at once on pytest-xdist workers.

Owns reading FLEET.toml (:mod:`.config`), turning each target into one
xdist-scheduled job (:mod:`.xdist_jobs`), running them (:mod:`.runner`),
the fleet's matrix, JUnit and JSON summary (:mod:`.report`) and comparing two
fleet reports (:mod:`.compare`). The ``jara-conform fleet`` command itself is
:mod:`conformance.cli.fleet`.

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`, :mod:`conformance.suite`,
:mod:`conformance.verifier`, :mod:`conformance.report`.
Start reading at :mod:`.runner`.
"""
