"""Exception and warning types of engsim.

All errors subclass built-in exceptions so that callers can catch them
without importing engsim (``except ValueError``).
"""

from __future__ import annotations

__all__ = ["EngsimError", "ModelError", "InputError", "InputWarning", "SimulationError", "OptionError"]


class EngsimError(Exception):
    """Base class of every error engsim raises on purpose."""


class ModelError(EngsimError, ValueError):
    """A physically invalid model (negative rate, indefinite inertia, singular K).

    Parameters
    ----------
    message : str
        What is wrong, in one sentence.
    field : str
        Dotted path of the offending field, e.g. ``"mounts[2].rates[1]"``.
    hint : str
        How to fix it.
    """

    def __init__(self, message: str, *, field: str = "", hint: str = ""):
        self.message = message
        self.field = field
        self.hint = hint
        super().__init__(self._text())

    def _text(self) -> str:
        parts = [p for p in (self.field, self.message) if p]
        text = ": ".join(parts)
        return f"{text}; {self.hint}" if self.hint else text


class InputError(EngsimError, ValueError):
    """A problem in an input file, located by file, line and field.

    ``str(err)`` is a single line: ``FILE:LINE: FIELD: MESSAGE; HINT``.
    """

    def __init__(self, message: str, *, path: str = "", line: int | None = None,
                 field: str = "", hint: str = ""):
        self.message = message
        self.path = str(path)
        self.line = line
        self.field = field
        self.hint = hint
        super().__init__(self._text())

    def _text(self) -> str:
        where = self.path or "<input>"
        if self.line is not None:
            where += f":{self.line}"
        parts = [where] + [p for p in (self.field, self.message) if p]
        text = ": ".join(parts)
        text = f"{text}; {self.hint}" if self.hint else text
        return " ".join(text.split())  # always one line


class InputWarning(UserWarning):
    """Something in an input file is suspicious but usable (e.g. principal axes
    that disagree with the inertia matrix)."""


class SimulationError(EngsimError, RuntimeError):
    """A MuJoCo simulation diverged or produced NaN."""


class OptionError(EngsimError, ValueError):
    """A request that cannot be met (bad option value: resolution, frequency range, ...)."""
