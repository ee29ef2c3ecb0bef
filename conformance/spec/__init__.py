"""The spec's vocabulary: what every other part of the suite speaks in.

Owns the rule catalogue (``rules.toml``, :mod:`.rules`), the return codes,
reply classes, state bits and operation groups (:mod:`.vocabulary`, read from
the IDL listing by :mod:`.idl_listing` where it holds them), verdicts and
levels (:mod:`.verdicts`), the certification ladder (:mod:`.ladder`), every
tolerance and time limit (:mod:`.tolerances`), the profiles (:mod:`.profile`,
``profiles/``) and the Hypothesis strategies of valid and invalid arguments
(:mod:`.strategies`).

May import: nothing of ``conformance`` but its version; ``jara_idl``.
Start reading at :mod:`.vocabulary`, then ``rules.toml``.
"""
