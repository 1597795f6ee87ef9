"""Bridges to the outside: PX4 over MAVLink, RotorPy, MCAP logs, animations.

Submodules (each imports its optional dependency only when used; ``import hmas.interop``
needs none of them):

``frames``
    ENU/FLU <-> NED/FRD, scalar-first <-> scalar-last quaternions, newtons <-> PX4 normalised
    thrust (:class:`~hmas.interop.frames.ThrustModel`).
``mavlink``
    The offboard bridge (``hmas mavlink land``): :class:`~hmas.interop.mavlink.BridgeCore`
    (decoding, safety, no I/O) and :func:`~hmas.interop.mavlink.run_bridge` (pymavlink).
``mavlink_sim``
    A vehicle simulator speaking the same MAVLink (``hmas mavlink sim``).
``rotorpy_adapter``
    :func:`~hmas.interop.rotorpy_adapter.run_landing_mission_rotorpy` (PyPI ``rotorpy``).
``mcap_log``
    :class:`~hmas.interop.mcap_log.McapLogger` (Foxglove schemas, PyPI ``mcap``) and helpers
    for landing, formation and tilting runs.
``animate``
    GIF / MP4 animations of formation, localization and landing runs.
``results_media``
    MCAP + animations from stored ``hmas reproduce`` results (``hmas media DIR``).

Install the optional dependencies with ``pip install 'hmas[interop]'``.
"""

__all__ = ["frames", "mavlink", "mavlink_sim", "rotorpy_adapter", "mcap_log", "animate",
           "results_media"]
