"""OpenRTM-aist: finding RT components by name and using their ports.

Owns naming-service discovery and connectors over service ports
(:mod:`.discovery`), the servo level's data ports (:mod:`.data_ports`) and the
CDR encoding their data travels in (:mod:`.cdr`).

May import: :mod:`conformance.spec`, :mod:`conformance.link`.
Start reading at :func:`.discovery.find_component`.
"""
