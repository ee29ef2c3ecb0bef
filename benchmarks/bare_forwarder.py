"""The floor of any Python forwarding hop: a Common servant that only forwards.

    python benchmarks/bare_forwarder.py COMMON_REF OUT_FILE

Serves, on a loopback port the OS chooses, one Common object whose every
operation calls the arm's and returns its reply, nothing else: no stamps, no
capture, no judge. ``proxy_latency.py`` measures it beside the proxy in the
same run, so what the proxy adds of its own (proxied - bare) is told apart
from what one more process on the call's way costs on this host. Writes a
``common:`` line to OUT_FILE once it serves; ends on SIGTERM or SIGINT.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

KEY = b"JARA_ARM_Common"


def main() -> int:
    import jara_idl
    import jara_idl.ior
    from omniORB import CORBA

    from conformance.spec.vocabulary import COMMON_OPERATIONS

    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        return 2
    common_ref, out = sys.argv[1], Path(sys.argv[2])
    jara_arm, jara_poa = jara_idl.load()
    orb = CORBA.ORB_init(["bare", "-ORBendPoint", "giop:tcp:127.0.0.1:"], CORBA.ORB_ID)
    poa = orb.resolve_initial_references("omniINSPOA")
    arm = orb.string_to_object(common_ref)._narrow(
        jara_arm.ManipulatorCommonInterface_Common
    )

    def forwarding(op: str):
        method = getattr(arm, op)
        return lambda self, *args: method(*args)

    servant_class = type(
        "BareCommon",
        (jara_poa.ManipulatorCommonInterface_Common,),
        {op: forwarding(op) for op in COMMON_OPERATIONS},
    )
    poa.activate_object_with_id(KEY, servant_class())
    poa._get_the_POAManager().activate()
    _, port = jara_idl.ior.iiop_address(orb.object_to_string(poa.id_to_reference(KEY)))
    out.write_text(f"common: corbaloc::127.0.0.1:{port}/{KEY.decode()}\n")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    while not stop.wait(1.0):
        pass
    # As the proxy does: omniORB's teardown at exit may abort; end here.
    os._exit(0)


if __name__ == "__main__":
    sys.exit(main())
