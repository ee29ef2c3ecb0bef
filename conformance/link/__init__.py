"""Reaching an arm and calling it.

Owns the client ORB (:mod:`.orb`), resolving and checking a target address
(:mod:`.target`), the instrumented client every call goes through, with its
deadline and reply classification (:mod:`.client`), the records each call
becomes (:mod:`.records`), the safety envelope no motion can bypass
(:mod:`.envelope`) and the arm's own URDF model (:mod:`.urdf_model`).

May import: :mod:`conformance.spec`.
Start reading at :class:`.client.ArmClient`.
"""
