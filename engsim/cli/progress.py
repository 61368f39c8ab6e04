"""The progress of a long command on stderr (the one progress display of the command line)."""

from __future__ import annotations

import sys
import time

__all__ = ["Progress"]


class Progress:
    """Progress of a long command on stderr: nothing for the first ~2 s (quick
    commands stay quiet), then a bar redrawn in place on a terminal, or
    otherwise one line per new stage and, within a long stage, one every
    :attr:`LINE_EVERY_S` (a CI log is never silent for long).  Called as
    ``progress(done, total, stage)``."""

    DELAY_S = 2.0
    LINE_EVERY_S = 5.0

    def __init__(self, what: str, stream=None):
        self.what = what
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last_draw = 0.0
        self.last_stage = None
        self.shown = False

    def __call__(self, done: int, total: int, stage: str = "", note: str = ""):
        """``note``: shown with the count (failures, a rate) without making a new stage."""
        now = time.perf_counter()
        if now - self.t0 < self.DELAY_S:
            return
        text = f"{stage} {note}".strip()
        if self.tty:
            if done < total and now - self.last_draw < 0.1:
                return
            width = 30
            fill = int(round(width * done / max(total, 1)))
            self.stream.write(f"\r{self.what} [{'#' * fill}{'.' * (width - fill)}] {done}/{total} {text:<24}")
        elif stage != self.last_stage or now - self.last_draw >= self.LINE_EVERY_S or (done == total and self.shown):
            self.stream.write(f"{self.what}: {done}/{total} {text} ({now - self.t0:.0f} s)\n")
        else:
            return
        self.stream.flush()
        self.last_draw, self.last_stage, self.shown = now, stage, True

    def close(self):
        """End the bar's line on a terminal (once: a second call writes nothing)."""
        if self.shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
        self.shown = False
