"""Where the identification and training outputs live by default, and how to load them.

``wamrt identify`` writes the identified parameter set (``PlanarWamParams`` as JSON); ``wamrt train`` writes
the network weights. The defaults below are checked in (and shipped as package data) so that experiments
are reproducible without re-running the excitation; the commands write elsewhere unless given
``--install``, which regenerates these.
"""

from __future__ import annotations

import json
from pathlib import Path

from wamrt.model.params import PARAMETER_SETS, PlanarWamParams

DATA_DIR = Path(__file__).resolve().parent / "data"
DEFAULT_IDENTIFIED_PATH = DATA_DIR / "identified_params.json"
DEFAULT_NETWORK_PATH = DATA_DIR / "compensator.json"
IDEAL_PLANT_IDENTIFIED_PATH = DATA_DIR / "ideal_plant" / "identified_params.json"
"""The identified set of the ideal plant (``wamrt/scenarios/ideal_plant.toml``), for comparison runs."""
IDEAL_PLANT_NETWORK_PATH = DATA_DIR / "ideal_plant" / "compensator.json"
"""The network trained on the ideal plant."""


def load_params(path: str | Path) -> PlanarWamParams:
    """An identified parameter set written by ``identify`` (the JSON object has a ``params`` table)."""
    data = json.loads(Path(path).read_text())
    table = data.get("params", data)
    return PlanarWamParams.from_dict(table)


def load_coulomb_params(path: str | Path) -> PlanarWamParams:
    """The paper's Eq. (1) fit (rigid body + Coulomb + viscous friction, no Stribeck term) stored with an
    identified set (its ``coulomb`` table, written by ``identify`` from the same excitation run)."""
    data = json.loads(Path(path).read_text())
    if "coulomb" not in data:
        raise KeyError(f"{path} has no 'coulomb' table (the Eq. (1) fit); regenerate it with wamrt identify")
    return PlanarWamParams.from_dict(data["coulomb"]["params"])


NOMINAL_KINDS = ("datasheet", "true", "identified", "identified_coulomb")
"""Named nominal models (besides a path to an identified set)."""


COULOMB_SUFFIX = "#coulomb"
"""Appended to an identified set's path: the set's own Eq. (1) fit (Coulomb + viscous), stored beside it."""


def resolve_params(spec: str) -> PlanarWamParams:
    """``datasheet`` | ``true`` | ``identified`` (the default artifact, Stribeck friction) |
    ``identified_coulomb`` (the default artifact's Eq. (1) fit: Coulomb + viscous) | a path to an
    identified set | that path + :data:`COULOMB_SUFFIX` (its Eq. (1) fit)."""
    if spec.endswith(COULOMB_SUFFIX):
        return load_coulomb_params(spec.removesuffix(COULOMB_SUFFIX))
    if spec in PARAMETER_SETS:
        return PARAMETER_SETS[spec]
    if spec == "identified":
        return load_params(DEFAULT_IDENTIFIED_PATH)
    if spec == "identified_coulomb":
        return load_coulomb_params(DEFAULT_IDENTIFIED_PATH)
    return load_params(spec)
