"""Errors a user can act on. The CLI prints them as one line and exits with their code."""
from __future__ import annotations

#: Exit codes, documented in the README and docs/cli.md.
EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_SOME_FAILED = 3  # batch: some parts failed, the others were written
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT, what shells report)


class CadGraspError(Exception):
    """Base of the errors cadgrasp reports to users."""

    exit_code = EXIT_INTERNAL


class InputError(CadGraspError):
    """A part file, tool file or option that cadgrasp cannot use. ``subject`` names the file."""

    exit_code = EXIT_BAD_INPUT

    def __init__(self, message: str, subject: str | None = None):
        super().__init__(message)
        self.message = message
        self.subject = subject

    def __str__(self) -> str:
        return f"{self.subject}: {self.message}" if self.subject else self.message

    def __reduce__(self):  # keeps the subject when the error comes back from a child process
        return (type(self), (self.message, self.subject))
