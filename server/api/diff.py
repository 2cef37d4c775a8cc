"""What changed between two JSON documents, field by field (an audit record's diff)."""

from __future__ import annotations

from typing import Any

MAX_CHANGES = 200


def _flat(doc: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(doc, dict) and doc:
        out: dict[str, Any] = {}
        for key, value in doc.items():
            out.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: doc}


def json_diff(before: Any, after: Any) -> dict[str, dict[str, Any]]:
    """`{"path.to.field": {"from": old, "to": new}}` for every leaf that differs (lists are
    compared whole); at most MAX_CHANGES entries."""
    old, new = _flat(before), _flat(after)
    changes: dict[str, dict[str, Any]] = {}
    for path in sorted(old.keys() | new.keys()):
        if old.get(path) != new.get(path) or (path in old) != (path in new):
            changes[path] = {"from": old.get(path), "to": new.get(path)}
            if len(changes) >= MAX_CHANGES:
                break
    return changes
