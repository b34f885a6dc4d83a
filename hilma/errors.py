"""User-facing errors: one line each, `FILE:LINE: field.path: message`, exit code 2."""

from __future__ import annotations

USER_ERROR_EXIT_CODE = 2


class HilmaUserError(Exception):
    """A mistake in the user's input (spec, flag, reference). Printed as lines, never as a traceback."""

    def __init__(self, lines: list[str] | str):
        self.lines = [lines] if isinstance(lines, str) else list(lines)
        super().__init__("\n".join(self.lines))


class HilmaJobError(Exception):
    """A job failed (an exception, or its worker was killed more often than the runner retries): one line
    on the console, exit code 2 like a user error; a traceback goes to the job's error.log, and completed
    jobs and checkpoints are kept."""

    exit_code = USER_ERROR_EXIT_CODE

    def __init__(self, line: str):
        self.lines = [line]
        super().__init__(line)


class NotImplementedInHilma(HilmaUserError):
    """A capability the schema describes but the compiler or runner does not build yet."""
