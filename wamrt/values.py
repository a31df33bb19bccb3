"""The base of the per-cycle value classes (a driver reading, an observer's estimates, a reference, a
controller's input, model terms): equal exactly when every field is, unhashable, shown with their fields.

They are plain classes, not NamedTuples or dataclasses: compiled (``wamrt.native``), their construction and
field reads are native, where a NamedTuple's ``__new__`` or a dataclass's generated ``__init__`` runs
interpreted and a NamedTuple's field read is a generic lookup; several are built every control cycle. They
are not tuples either: no unpacking or indexing.
"""

from __future__ import annotations

from typing import Any, ClassVar


class Value:
    """Equality, ``repr`` and ``fields()`` from the subclass's ``FIELDS``."""

    FIELDS: ClassVar[tuple[str, ...]] = ()
    """The subclass's field names, in declaration order."""

    def fields(self) -> tuple[Any, ...]:
        """Every field's value, in ``FIELDS`` order."""
        return tuple([getattr(self, k) for k in self.FIELDS])

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and isinstance(other, Value) and self.fields() == other.fields()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        body = ", ".join(f"{k}={getattr(self, k)!r}" for k in self.FIELDS)
        return f"{type(self).__name__}({body})"
