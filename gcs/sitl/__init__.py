"""The ground-station side of a SITL run: talking to real MAVLink vehicles over UDP."""
