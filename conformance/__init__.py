"""jara-conformance: the conformance suite for the JARA Manipulator Common Interface.

The suite is a CORBA client. It reaches every arm, the bundled reference
included, through CORBA alone and never imports ``reference_impl``.
"""

from importlib import metadata

try:
    __version__ = metadata.version("jara-conformance")
except metadata.PackageNotFoundError:  # pragma: no cover - running from a tree
    __version__ = "0.0.0+unknown"
