"""The library's parameter names back into the command line's flags.

A library message names a Python parameter in keyword syntax (``timestep=1e-4``, ``mounts="weld"``,
``frf=True``); on the command line the same message should name the flag the user typed.  The
running command's parser knows both spellings (its options' ``dest`` and their long option strings),
so the error handler rewrites, for the names that are dests of that command only:

- ``name="VALUE"`` or ``name='VALUE'`` -> ``--flag VALUE`` (the quotes go)
- ``name=True`` -> ``--flag``
- ``name=False`` and ``name=None`` -> ``without --flag``
- ``name=VALUE`` -> ``--flag VALUE``

A name is matched as a whole word (``mount=`` is not found inside ``nmount=`` or ``static_mount=``),
not after a ``.`` (a field such as ``mounts[2].rates=`` is left alone), a ``/`` or a backslash (a file
name), a quote (a value the user gave, echoed as ``'ratio=3'``) or a ``-`` (a flag), and not before
``==``.
"""

from __future__ import annotations

import re

__all__ = ["translate"]

_VALUE = r"""(?:"(?P<dq>[^"]*)"|'(?P<sq>[^']*)'|(?P<const>True|False|None)(?![\w.])|)"""


def translate(message: str, flags: dict) -> str:
    """``message`` with each ``name=value`` of a ``dest`` in ``flags`` (dest -> ``--flag``) as that flag.

    Parameters
    ----------
    message : str
        A library message (an error or a warning).
    flags : dict
        The running command's options: ``dest`` -> its first long option string
        (:attr:`engsim.cli.common.Parser.flags`).

    Returns
    -------
    str
        The message as the command line says it; unchanged where it names no such parameter.
    """
    if not flags or "=" not in message:
        return message
    names = "|".join(re.escape(n) for n in sorted(flags, key=len, reverse=True))
    pattern = re.compile(rf"(?<![\w.\-/\\'\"])(?P<name>{names})=(?!=){_VALUE}")

    def flag(m):
        option = flags[m.group("name")]
        const = m.group("const")
        if const == "True":
            return option
        if const in ("False", "None"):
            return f"without {option}"
        quoted = m.group("dq") if m.group("dq") is not None else m.group("sq")
        return f"{option} {quoted}" if quoted is not None else f"{option} "

    return pattern.sub(flag, message)
