"""The reference arm: a simulated JARA arm that obeys every rule of the spec.

It serves ``JARA_ARM::ManipulatorCommonInterface_Common`` and ``_Middle`` over
CORBA (``jara-conform serve``). The suite reaches it only through CORBA.
"""
