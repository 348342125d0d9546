"""Errors that reach the user as one line.

Every problem with what a user gave simfc (a scenario file, a ``--set`` override, a command-line
flag) is raised as :class:`InputError`, which names the field and the reason. The CLI turns it
into one line on stderr and exit status 2, before anything is written.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: ``field`` names what was wrong, ``reason`` says why.

    Args:
        field: dotted name of the offending key or flag (``flocking.r1_m``, ``--set``).
        reason: a short sentence, no trailing full stop.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}" if field else reason)
