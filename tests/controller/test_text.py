"""The one rule for free text (`controller.text`): which characters it refuses, by their
Unicode category, and what multi-line text may hold besides."""

from __future__ import annotations

import sys
import unicodedata

import pytest
from pydantic_core import PydanticCustomError

from tribo.controller.text import (
    LINE_BREAKS,
    REFUSED_CATEGORIES,
    check_multiline,
    check_text,
    refused_character,
)

BIDI_CONTROLS = "\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
"""Every bidirectional formatting character Unicode has (UAX #9)."""


def test_every_c0_and_c1_control_and_every_bidi_control_is_refused():
    controls = [chr(c) for c in (*range(0x00, 0x20), 0x7F, *range(0x80, 0xA0))]
    assert len(controls) == 65
    for ch in [*controls, *BIDI_CONTROLS]:
        assert refused_character(f"a{ch}b") == ch, f"U+{ord(ch):04X}"
        with pytest.raises(PydanticCustomError) as refused:
            check_text(f"a{ch}b")
        assert f"U+{ord(ch):04X} (" in str(refused.value)
        assert refused.value.type == "unprintable"


def test_the_refused_are_exactly_the_categories_over_the_whole_of_unicode():
    refused = accepted = 0
    for code in range(sys.maxunicode + 1):
        ch = chr(code)
        if unicodedata.category(ch) in REFUSED_CATEGORIES:
            assert refused_character(ch) == ch
            refused += 1
        else:
            assert refused_character(ch) is None
            accepted += 1
    assert set(REFUSED_CATEGORIES) == {"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"}
    assert refused > 900_000 and accepted > 140_000  # unassigned and private use: most


@pytest.mark.parametrize("text", ["pin 17", "Dr. Kranjčević", "e\u0301", "μ = 0,3 – ok",
                                  "摩擦試験", "قرص", "\u00a0no-break space", "🙂", ""])
def test_letters_marks_spaces_and_symbols_of_any_script_pass(text):
    assert check_text(text) == text
    assert check_multiline(text) == text


def test_multiline_text_takes_line_feeds_and_tabs_and_nothing_else_refused():
    assert LINE_BREAKS == {"\n", "\t"}
    assert check_multiline("one\ntwo\tthree\n") == "one\ntwo\tthree\n"
    for ch in "\r\x0b\x0c\x85\u2028\u2029\u202e\x00":
        assert refused_character(f"a{ch}", multiline=True) == ch
        with pytest.raises(PydanticCustomError, match="line breaks and tabs are allowed"):
            check_multiline(f"a{ch}")
    with pytest.raises(PydanticCustomError, match=r"U\+000A \(a control character\)$"):
        check_text("one\ntwo")


def test_the_first_refused_character_is_named():
    with pytest.raises(PydanticCustomError) as refused:
        check_text("a\u202eb\x00")
    assert str(refused.value) == ("must not contain the control or format character U+202E "
                                  "(RIGHT-TO-LEFT OVERRIDE)")
