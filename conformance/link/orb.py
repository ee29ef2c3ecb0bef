"""The suite's one client ORB.

omniORB allows one ORB per process and reads its options only at the first
``ORB_init``, so the suite initialises it here, once.

Connections are bounded by the call deadline: omniORB's
``clientConnectTimeOutPeriod``, when non-zero, replaces the call deadline for
the whole first call on a new connection, so an arm that accepts connections
but never answers would hold that call for the connect timeout instead of its
deadline. It is therefore left at 0 ("use the call timeout"). References that
the suite does not wrap in a client with its own deadline (those it obtains
through other objects) get a fallback call timeout, so no call can hang a run.
"""

from __future__ import annotations

import threading

import jara_idl
from omniORB import CORBA

# The deadline (s) of a call on a reference nobody set a deadline on.
FALLBACK_CALL_TIMEOUT_S = 30.0

_lock = threading.Lock()
_orb: CORBA.ORB | None = None


def client_orb() -> CORBA.ORB:
    """The process's ORB, initialised on first use, with the stubs loaded."""
    global _orb
    with _lock:
        if _orb is None:
            # Stubs first: their types must be registered before any call
            # unmarshals a reply carrying them.
            jara_idl.load()
            args = [
                "jara-conformance",
                "-ORBclientConnectTimeOutPeriod",
                "0",
                "-ORBclientCallTimeOutPeriod",
                str(int(FALLBACK_CALL_TIMEOUT_S * 1000)),
            ]
            _orb = CORBA.ORB_init(args, CORBA.ORB_ID)
        return _orb
