"""The one rule for the text people type into the console: recipe names, the test
section's names, ids, tags and notes, API tokens' labels.

Refused in all of them: the code points of the Unicode categories in `REFUSED_CATEGORIES`,
i.e. control characters (C0 and C1: NUL, BEL, ESC, U+0085 NEXT LINE, U+009B CSI, ...),
format characters (the bidirectional overrides, embeddings and isolates such as U+202E,
zero-width characters, the soft hyphen, U+FEFF), surrogates, private-use and unassigned
code points, and the line and paragraph separators U+2028/U+2029. Such text would break
the CSV and report lines, drive the terminal a log is read in (CSI), or read differently
from what it is (after U+202E RIGHT-TO-LEFT OVERRIDE the rest shows reversed: "photo",
U+202E, "gpj.exe" reads as "photoexe.jpg"). Multi-line text (notes) may hold line breaks
(U+000A) and tabs (U+0009), and nothing else of these.
"""

from __future__ import annotations

import unicodedata

from pydantic_core import PydanticCustomError

__all__ = ["LINE_BREAKS", "REFUSED_CATEGORIES", "RULE", "check_multiline", "check_text",
           "refused_character"]

REFUSED_CATEGORIES: dict[str, str] = {
    "Cc": "a control character", "Cf": "a format character", "Cs": "a surrogate",
    "Co": "a private-use character", "Cn": "an unassigned code point",
    "Zl": "the line separator", "Zp": "the paragraph separator"}
"""Unicode general categories no free text may hold, and what each is called in a refusal."""
LINE_BREAKS = frozenset("\n\t")
"""What multi-line text (notes) may hold of the refused: line feeds and tabs."""
RULE = "no control or format characters"
"""The rule in a few words, for descriptions of fields and parameters."""


def refused_character(text: str, *, multiline: bool = False) -> str | None:
    """The first character of `text` the rule refuses (`multiline`: line feeds and tabs
    allowed), or None."""
    for ch in text:
        if unicodedata.category(ch) in REFUSED_CATEGORIES and not (
                multiline and ch in LINE_BREAKS):
            return ch
    return None


def _refusal(ch: str, multiline: bool) -> PydanticCustomError:
    name = unicodedata.name(ch, "") or REFUSED_CATEGORIES[unicodedata.category(ch)]
    tail = "; line breaks and tabs are allowed" if multiline else ""
    return PydanticCustomError(
        "unprintable", "must not contain the control or format character {code} ({name})"
        + tail, {"code": f"U+{ord(ch):04X}", "name": name})


def check_text(text: str) -> str:
    """`text` when it holds none of the refused characters; a validation error naming the
    first one otherwise (a pydantic validator: a name, an id, a tag, a label)."""
    ch = refused_character(text)
    if ch is not None:
        raise _refusal(ch, multiline=False)
    return text


def check_multiline(text: str) -> str:
    """`check_text`, with line feeds and tabs allowed (notes)."""
    ch = refused_character(text, multiline=True)
    if ch is not None:
        raise _refusal(ch, multiline=True)
    return text
