"""Conformance cases, one module per section of the spec."""
