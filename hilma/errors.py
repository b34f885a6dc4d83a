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



def did_you_mean(name: object, valid, prefix: str = "") -> str:
    """"; did you mean X?" for the name of `valid` closest to `name` (two when both are as close), or "" when
    none is close (difflib's ratio under 0.6)."""
    import difflib

    name = str(name)
    scored = sorted(((difflib.SequenceMatcher(None, name, str(v)).ratio(), str(v)) for v in valid),
                    key=lambda t: -t[0])
    close = [v for r, v in scored if r >= 0.6 and r >= scored[0][0] - 0.05][:2]
    return f"; did you mean {' or '.join(prefix + c for c in close)}?" if close else ""


def choices(name: object, valid, what: str = "valid", prefix: str = "") -> str:
    """" (valid: a, b, c); did you mean b?": what to append to a line about an unknown `name`. `prefix` goes
    before the suggestion (`pretrained:`)."""
    valid = [str(v) for v in valid]
    return f" ({what}: {', '.join(valid) if valid else 'none'}){did_you_mean(name, valid, prefix)}"
