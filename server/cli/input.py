"""The command line's refusal of its input: one line per problem, exit code 2."""

from __future__ import annotations

from pathlib import Path

from tribo.controller.recipe import RecipeError
from tribo.controller.sim.rig_file import RigConfigError

EXIT_FAILED = 1
EXIT_INVALID = 2


class InputError(Exception):
    """Input refused: one line per problem, each prefixed with the file it came from."""

    def __init__(self, lines: list[str]) -> None:
        self.lines = lines
        super().__init__("\n".join(lines))


def read_text(path: str, what: str) -> str:
    """The UTF-8 text of `path`; a file that cannot be read is one line naming `what`."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError([f"{path}: cannot read the {what}: {exc.strerror}"]) from None
    except UnicodeDecodeError:
        raise InputError([f"{path}: the {what} is not UTF-8 text"]) from None


def error_lines(path: str, errors: list[dict]) -> InputError:
    """One line per `{loc, msg}` error: the file, the field's path, what is wrong."""
    lines = []
    for error in errors:
        loc = ".".join(str(part) for part in error["loc"])
        lines.append(f"{path}: {loc}: {error['msg']}" if loc else f"{path}: {error['msg']}")
    return InputError(lines)


def refused(path: str, exc: RecipeError | RigConfigError) -> InputError:
    """A refused recipe or rig file, one line per error."""
    return error_lines(path, exc.errors)
