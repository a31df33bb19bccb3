"""Common parts of an emulated puck: address filtering, property storage, error counting, emitting frames."""

from __future__ import annotations

import logging
from collections.abc import Callable

from wamrt.protocol import codec, ids
from wamrt.protocol.errors import ProtocolError, UnknownPropertyError
from wamrt.protocol.properties import PropertyTable

log = logging.getLogger(__name__)

Emit = Callable[[int, bytes], None]
"""Send one frame (arbitration id, payload) on the bus."""


class ErrorCounter:
    """Counts protocol errors per kind and logs the first of each kind once."""

    def __init__(self, owner: str) -> None:
        self.owner = owner
        self.counts: dict[str, int] = {}

    def count(self, kind: str, detail: str = "") -> None:
        """Count one error of ``kind``; log it if it is the first of its kind."""
        n = self.counts.get(kind, 0)
        self.counts[kind] = n + 1
        if n == 0:
            log.warning("%s: first %s frame (%s); further ones are only counted", self.owner, kind, detail)


class BusNode:
    """A puck on the bus: its node id, the groups it listens to and its property values.

    Subclasses implement :meth:`handle`; replies leave through ``emit``.
    """

    def __init__(self, node: int, groups: frozenset[int], emit: Emit) -> None:
        self.node = node
        self.groups = groups
        self.emit = emit
        self.props: dict[int, int] = {}
        self.errors = ErrorCounter(f"puck {node}")

    def accepts(self, parsed: ids.ParsedId) -> bool:
        """True if a frame with this id is addressed to this puck (its id, or one of its groups)."""
        if parsed.group:
            return parsed.to in self.groups
        return parsed.to == self.node

    def table(self) -> PropertyTable:
        """The property table the puck answers with right now."""
        raise NotImplementedError

    def reply_property(self, prop: int) -> None:
        """Answer a GET of ``prop`` to group 6 with DLC 4 (16-bit) or 6 (32-bit)."""
        table = self.table()
        if not table.known(prop):
            raise UnknownPropertyError(f"{table.name} has no property {prop}")
        wide = table.width(prop) == 32
        value = self.read_property(prop)
        self.emit(ids.property_reply_id(self.node), codec.encode_reply(prop, value, wide))

    def read_property(self, prop: int) -> int:
        """Current value of a (known) property; 0 if never set."""
        return self.props.get(prop, 0)

    def handle(self, parsed: ids.ParsedId, data: bytes, now: float) -> None:
        """Handle one frame addressed to this puck (at emulator time ``now`` s)."""
        raise NotImplementedError

    def note_set_length(self, data: bytes) -> None:
        """Count a SET shorter than DLC 6 (``short_set``): it is taken, with its 16-bit value.

        No Barrett host sends one (libbarrett's ``Puck::setProperty`` and btclient's ``compile`` always
        send DLC 6), and whether the real firmware takes it is not documented; the firmware's own replies
        for 16-bit properties do use DLC 4, so the emulated pucks take it and make it visible."""
        if len(data) != codec.SET_DLC:
            self.errors.count("short_set", f"DLC {len(data)} SET {data.hex()}")

    def handle_safely(self, parsed: ids.ParsedId, data: bytes, now: float) -> None:
        """:meth:`handle`, counting protocol errors instead of raising them."""
        try:
            self.handle(parsed, data, now)
        except ProtocolError as exc:
            self.errors.count(exc.kind, str(exc))
