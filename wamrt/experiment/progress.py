"""Progress of the long commands (the robustness map, ensembles, ``wamrt fidelity``'s lock-step members,
identification and training) on stderr, so that their stdout stays what they print as results.

On a terminal a tqdm bar with its rate and ETA; elsewhere (a log, a pipe, or when the command prints JSON)
no bar but a plain line at every tenth of the run with the elapsed time and the ETA, so that a log still
shows how far a run got. ``Progress.off()`` shows nothing (library calls, tests). A progress display only
reads counts: it never changes what a run computes.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, TextIO

from tqdm import tqdm

LINE_STEPS = 10
"""Without a bar: a line each time another 1/LINE_STEPS of the run is done (and at the end)."""


def _clock(s: float) -> str:
    s = max(0.0, s)
    m, sec = divmod(round(s), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class Progress:
    """Progress through ``total`` units of ``unit`` (members, cycles, epochs), shown as ``desc``.

    ``json_output``: the command prints JSON on stdout; no bar then (lines on stderr only). ``stream``:
    where to show it (default stderr); a bar needs it to be a terminal. ``enabled=False``: nothing."""

    def __init__(
        self,
        total: int,
        desc: str,
        unit: str = "it",
        *,
        json_output: bool = False,
        stream: TextIO | None = None,
        enabled: bool = True,
        leave: bool = True,
    ) -> None:
        self.total = max(0, int(total))
        self.desc = desc
        self.unit = unit
        self.done = 0
        self._stream = stream if stream is not None else sys.stderr
        self._t0 = time.monotonic()
        self._next_line = 1
        self._bar: Any = None
        if not enabled:
            self.mode = "off"
        elif not json_output and _is_tty(self._stream):
            self.mode = "bar"
            # A terminal that reports no width (a pty nobody sized) would get an empty bar.
            width = _width(self._stream)
            self._bar = tqdm(
                total=self.total,
                desc=desc,
                unit=unit,
                file=self._stream,
                leave=leave,
                dynamic_ncols=width > 0,
                ncols=None if width > 0 else 100,
                nrows=None if width > 0 else 24,
            )
        else:
            self.mode = "lines"

    @classmethod
    def off(cls) -> Progress:
        """A progress that shows nothing."""
        return cls(0, "", enabled=False)

    def update(self, done: int, postfix: str | None = None) -> None:
        """``done`` units are done so far (a count, not an increment); ``postfix``: shown beside the bar
        (e.g. a training loss)."""
        done = min(int(done), self.total) if self.total else int(done)
        step, self.done = done - self.done, done
        if self._bar is not None:
            if step > 0:
                self._bar.update(step)
            if postfix is not None:
                self._bar.set_postfix_str(postfix, refresh=False)
        elif self.mode == "lines" and self.total and done * LINE_STEPS >= self._next_line * self.total:
            self._next_line = done * LINE_STEPS // self.total + 1
            self._line(postfix)

    def __call__(self, done: int, total: int | None = None) -> None:
        """As ``update``: the ``progress(done, total)`` callback the runs take; a ``total`` other than this
        one's replaces it (the run knows its size best)."""
        if total is not None and int(total) != self.total and total > 0:
            self.total = int(total)
            self._next_line = self.done * LINE_STEPS // self.total + 1
            if self._bar is not None:
                self._bar.total = self.total
                self._bar.refresh()
        self.update(done)

    def _line(self, postfix: str | None) -> None:
        elapsed = time.monotonic() - self._t0
        pct = 100.0 * self.done / self.total
        text = f"{self.desc}: {self.done}/{self.total} {self.unit} ({pct:.0f} %), {_clock(elapsed)} elapsed"
        if 0 < self.done < self.total:
            text += f", ETA {_clock(elapsed * (self.total - self.done) / self.done)}"
        if postfix:
            text += f", {postfix}"
        print(text, file=self._stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _width(stream: TextIO) -> int:
    """The terminal's width in columns (0: unknown)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, ValueError, OSError):
        return 0


def _is_tty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
