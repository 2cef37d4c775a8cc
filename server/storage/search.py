"""How runs are found in the history: two lower-cased texts kept with each run's documents,
written when the run is stored, so that the search is plain `LIKE` (the same SQL on SQLite
and PostgreSQL, whose JSON functions differ).

- `search_text`: the recipe's name and every text of the test section (materials, ids,
  lubricant, operator, notes, tags), one per line: `q` matches when each of its words is a
  part of it.
- `filter_keys`: one line per exact key, `material=...` (the specimen's and the
  counterface's), `tag=...`, `lubricant=...`, with a line break before and after each, so
  that a filter matches a whole value and never a part of another.

The test section's texts hold no control characters (`server.api.run_metadata`), so a
line break separates them unambiguously; a word of `q` holds none either (the API refuses
them).
"""

from __future__ import annotations

from typing import Any

MAX_QUERY_WORDS = 10
"""Words of `q` looked for (each must match); more is refused: every word is one more
LIKE over each run's text."""


def _texts(value: Any) -> list[str]:
    """The strings of a JSON value, depth first (keys excluded)."""
    if isinstance(value, str):
        return [value]
    if isinstance(value, dict):
        return [t for v in value.values() for t in _texts(v)]
    if isinstance(value, list):
        return [t for v in value for t in _texts(v)]
    return []


def _part(test: dict[str, Any], name: str) -> dict[str, Any]:
    part = test.get(name)
    return part if isinstance(part, dict) else {}


def search_text(recipe_name: Any, test: dict[str, Any] | None) -> str:
    """What `q` is matched against: the recipe's name and every text of the test section,
    lower-cased, one per line."""
    texts = [recipe_name] if isinstance(recipe_name, str) else []
    texts += _texts(test or {})
    return "\n".join(t.lower() for t in texts)


def filter_key(kind: str, value: str) -> str:
    """One exact key as `filter_keys` holds it, between line breaks."""
    return f"\n{kind}={value.lower()}\n"


def filter_keys(test: dict[str, Any] | None) -> str:
    """The exact keys of a test section: its materials, its tags and its lubricant."""
    test = test or {}
    keys = []
    for part in ("specimen", "counterface"):
        material = _part(test, part).get("material")
        if isinstance(material, str):
            keys.append(("material", material))
    tags = test.get("tags")
    for tag in tags if isinstance(tags, list) else []:
        if isinstance(tag, str):
            keys.append(("tag", tag))
    if isinstance(test.get("lubricant"), str):
        keys.append(("lubricant", test["lubricant"]))
    lines = sorted({f"{kind}={value.lower()}" for kind, value in keys})
    return "\n" + "".join(f"{line}\n" for line in lines) if lines else ""


def query_words(q: str) -> list[str]:
    """The words of `q`, lower-cased (ValueError beyond MAX_QUERY_WORDS)."""
    words = q.lower().split()
    if len(words) > MAX_QUERY_WORDS:
        raise ValueError(f"at most {MAX_QUERY_WORDS} words, got {len(words)}")
    return words
