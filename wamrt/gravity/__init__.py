"""Calibrated gravity: the fit of two first-moment vectors to holding torques (``fit``) and the calibration
file that carries them, and the model it makes (``calfile``). ``wamrt calibrate`` (``wamrt.calibration``)
measures the torques; ``[daemon] gravity_calibration`` loads the file."""
