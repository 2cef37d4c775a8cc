"""The command line's refusal of its input: one line per problem, exit code 2."""

from __future__ import annotations

EXIT_FAILED = 1
EXIT_INVALID = 2


class InputError(Exception):
    """Input refused: one line per problem, each prefixed with the file it came from."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        super().__init__("\n".join(lines))
