"""Adapters between the sans-IO agent core and the outside world.

- :mod:`uav_agent.adapters.mavlink_link`: the UAV's own autopilot over MAVLink 2
  (fw_sim or a real ArduPlane), as ``Telemetry`` in and ``GoTo`` / ``Loiter`` out.
- :mod:`uav_agent.adapters.zenoh_mesh` and :mod:`uav_agent.adapters.mesh_envelope`: the
  emulated radio mesh between agent processes.

Nothing is imported here, so loading one adapter never pulls in another's dependencies.
"""
