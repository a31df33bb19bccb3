"""wamrt: real-time impedance control of a Barrett WAM over the CAN puck protocol."""

from wamrt.native import install_guard

install_guard()
