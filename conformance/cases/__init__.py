"""The conformance cases: one module per section of the spec.

Each ``test_*.py`` module holds the cases of one section; each case names the
rule ids it judges (``@pytest.mark.rules``) and judges them through the
``judge`` fixture of :mod:`conformance.suite.plugin`. Helpers that several
case files share live in ``_*.py`` modules of their own; a case file never
imports another. See ``README.md`` beside this file for how to write a case.

May import: :mod:`conformance.spec`, :mod:`conformance.link`,
:mod:`conformance.openrtm`, :mod:`conformance.suite`.
Start reading at ``README.md``, then ``test_s2_common.py``.
"""
