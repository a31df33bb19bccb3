"""``Observer``'s optional members with their neutral values, for an observer that has no notion of them.

Interpreted, not compiled (``wamrt.native``): the observers that inherit it run interpreted, and an
interpreted class cannot inherit from a compiled one.
"""

from __future__ import annotations

from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


class NeutralMembers:
    """``Observer``'s members for an observer with no notion of stuck joints, free motion or cached terms:
    inherit it."""

    stuck: tuple[bool, bool] = (False, False)
    free_motion: bool = False

    def cached_terms(self, model: PlanarWamModel, q: Vec2, qd: Vec2) -> DynamicsTerms | None:
        """None: this observer keeps no terms."""
        return None
