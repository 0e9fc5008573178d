"""Adapters between the sans-IO agent core and the outside world.

- :mod:`uav_agent.adapters.mavlink_link`: the UAV's own autopilot over MAVLink 2
  (fw_sim or a real ArduPlane), as ``Telemetry`` in and ``GoTo`` / ``Loiter`` out.
- :mod:`uav_agent.adapters.zenoh_mesh` and :mod:`uav_agent.adapters.mesh_envelope`: the
  emulated radio mesh between agent processes.
- :mod:`uav_agent.adapters.zenoh_sync` and :mod:`uav_agent.adapters.lockstep_clock`: a
  lockstep SITL run's phases over Zenoh, and the clock they set.

Nothing is imported here, so loading one adapter never pulls in another's dependencies.
"""

import os
import sys

if os.environ.get("MAVLINK20") and "pymavlink.mavutil" not in sys.modules:
    # A MAVLink-2-only process (MAVLINK20 set, as `gcs run` starts its agents): pymavlink's
    # mavutil imports its whole MAVLink 1 "all" dialect at import time only so that
    # PyInstaller bundles it, and tolerates its absence. Marked absent, it is skipped: about
    # 18 MB less per agent, which counts with 50 of them on one machine.
    sys.modules.setdefault("pymavlink.dialects.v10.all", None)  # type: ignore[arg-type]
