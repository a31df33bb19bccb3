"""Gravity calibration (``wamrt calibrate``): the arm held at a set of poses in position control, the
commanded holding torque averaged from both sides (``procedure``), live over the daemon's RPC (``live``) or
lock-step on the daemon's cycle (``lockstep``); the fit and the file are ``wamrt.gravity``'s."""
