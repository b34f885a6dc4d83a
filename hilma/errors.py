"""User-facing errors: one line each, `FILE:LINE: field.path: message`, exit code 2."""

from __future__ import annotations

USER_ERROR_EXIT_CODE = 2


class HilmaUserError(Exception):
    """A mistake in the user's input (spec, flag, reference). Printed as lines, never as a traceback."""

    def __init__(self, lines: list[str] | str):
        self.lines = [lines] if isinstance(lines, str) else list(lines)
        super().__init__("\n".join(self.lines))


class NotImplementedInHilma(HilmaUserError):
    """A capability the schema describes but the compiler or runner does not build yet."""
