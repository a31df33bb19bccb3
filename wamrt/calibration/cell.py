"""The gravity calibration of one robustness-map cell's plant (``wamrt experiment --robustness --calibrate``):
the procedure of ``wamrt calibrate --lockstep`` on the cell's emulated arm and nominal model, whose fitted
first moments then replace the model's gravity for both controllers and the observer.

The map (``wamrt.experiment.robustness``) sits below this package and takes the function as its
``calibrate`` hook; ``wamrt.calibration.cli`` registers it for the ``experiment`` command."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from wamrt.gravity.fit import CalibrationError

if TYPE_CHECKING:  # the map's types; importing the map itself waits for the first calibration
    from wamrt.config import Scenario
    from wamrt.experiment.robustness import Cell

_CALIBRATIONS: dict[str, Any] = {}
"""This process's calibrated nominal models (or the calibration's error), by cell, scenario and rate."""


def calibrated_nominal(cell: Cell, base: Scenario, rate_hz: float) -> Any:
    """``cell``'s nominal model with the gravity the calibration procedure measures on the cell's plant
    (lock-step, at ``rate_hz``); a ``CalibrationError`` when the procedure fails there. Each cell is
    calibrated once per process."""
    from wamrt.calibration.lockstep import calibrate_lockstep
    from wamrt.experiment.robustness import MODEL_KINDS
    from wamrt.experiment.runner import resolve_compensator, resolve_nominal
    from wamrt.gravity.calfile import calibrated_model

    key = json.dumps([cell.params(), base.to_table(), rate_hz], sort_keys=True, default=str)
    if key not in _CALIBRATIONS:
        nominal, compensator = MODEL_KINDS[cell.model]
        model, _ = resolve_nominal(nominal)
        comp, _ = resolve_compensator(compensator)
        try:
            cal = calibrate_lockstep(cell.scenario(base), model, comp, rate_hz=rate_hz)
            _CALIBRATIONS[key] = calibrated_model(model, cal.moments)
        except CalibrationError as e:
            _CALIBRATIONS[key] = e
    found = _CALIBRATIONS[key]
    if isinstance(found, CalibrationError):
        raise found
    return found
