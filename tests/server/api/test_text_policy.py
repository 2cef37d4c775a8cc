"""One rule for every free text the API takes (`controller.text`): a recipe's name, the
test section's names, ids, tags and notes, an API token's label refuse the same control,
format and bidirectional characters with the same message naming the character, and
accept the same letters of any script."""

from __future__ import annotations

import pytest

from tests.server.api.lab import SHORT, open_lab

REFUSED = {"\x00": "U+0000 (a control character)", "\x1b": "U+001B (a control character)",
           "\x7f": "U+007F (a control character)", "\x85": "U+0085 (a control character)",
           "\x9b": "U+009B (a control character)",
           "\u202e": "U+202E (RIGHT-TO-LEFT OVERRIDE)",
           "\u2066": "U+2066 (LEFT-TO-RIGHT ISOLATE)", "\u200b": "U+200B (ZERO WIDTH SPACE)",
           "\ufeff": "U+FEFF (ZERO WIDTH NO-BREAK SPACE)", "\u2028": "U+2028 (LINE SEPARATOR)",
           "\ue000": "U+E000 (a private-use character)"}
"""Each refused character with how the refusal names it."""
ACCEPTED = "Dr. Kranjčević · μ 0,3 – 摩擦 🙂"


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    with open_lab(f"sqlite:///{tmp_path_factory.mktemp('text') / 'tribo.db'}") as lab:
        yield lab


def fields(text: str) -> list[tuple[str, str, dict, list]]:
    """(method, url, body, the field's loc) for each free text holding `text`."""
    return [
        ("POST", "/api/recipes/validate", {**SHORT, "name": f"a{text}b"}, ["name"]),
        ("POST", "/api/runs", {"recipe": SHORT, "test": {"lubricant": f"oil{text}"}},
         ["test", "lubricant"]),
        ("POST", "/api/runs", {"recipe": SHORT, "test": {"operator": f"{text}otto"}},
         ["test", "operator"]),
        ("POST", "/api/runs", {"recipe": SHORT, "test": {"specimen": {"id": f"pin{text}1"}}},
         ["test", "specimen", "id"]),
        ("POST", "/api/runs", {"recipe": SHORT,
                               "test": {"counterface": {"material": f"st{text}eel"}}},
         ["test", "counterface", "material"]),
        ("POST", "/api/runs", {"recipe": SHORT, "test": {"tags": ["ok", f"t{text}"]}},
         ["test", "tags", 1]),
        ("POST", "/api/runs", {"recipe": SHORT, "test": {"notes": f"line 1\nline{text}2"}},
         ["test", "notes"]),
        ("POST", "/api/tokens", {"user": "otto", "label": f"ci{text}"}, ["label"]),
    ]


@pytest.mark.parametrize("char", REFUSED)
def test_every_free_text_refuses_the_same_characters_naming_them(lab, char):
    before = lab.client.get("/api/runs", headers=lab.token("vera")).json()["total"]
    tokens = len(lab.client.get("/api/tokens", headers=lab.token("ada")).json())
    for method, url, body, loc in fields(char):
        r = lab.client.request(method, url, json=body, headers=lab.token("ada"))
        assert r.status_code == 422, (url, loc, r.text)
        (error,) = r.json()["detail"]
        prefix = ["recipe"] if url == "/api/runs" and loc == ["name"] else []
        assert error["loc"] == prefix + loc, error
        assert error["type"] == "unprintable", error
        assert error["msg"].startswith("must not contain the control or format character "
                                       + REFUSED[char]), error
    assert lab.client.get("/api/runs", headers=lab.token("vera")).json()["total"] == before
    assert len(lab.client.get("/api/tokens", headers=lab.token("ada")).json()) == tokens


def test_every_free_text_takes_letters_of_any_script(lab):
    admin = lab.token("ada")
    for method, url, body, _loc in fields(ACCEPTED):
        if url == "/api/runs":  # queued, not run: cancelled at once
            r = lab.client.request(method, url, json=body, headers=admin)
            assert r.status_code == 201, r.text
            assert lab.client.delete(f"/api/runs/{r.json()['id']}",
                                     headers=admin).status_code in (200, 409)
        else:
            r = lab.client.request(method, url, json=body, headers=admin)
            assert r.status_code in (200, 201), r.text


def test_notes_alone_keep_line_breaks_and_tabs(lab):
    admin = lab.token("ada")
    r = lab.client.post("/api/recipes/validate", json={**SHORT, "name": "a\tb"},
                        headers=admin)
    assert r.status_code == 422 and "U+0009" in r.json()["detail"][0]["msg"]
    r = lab.client.post("/api/runs", headers=admin, json={
        "recipe": SHORT, "test": {"lubricant": "a\nb"}})
    assert r.status_code == 422 and "U+000A" in r.json()["detail"][0]["msg"]
    r = lab.client.post("/api/runs", headers=admin, json={
        "recipe": SHORT, "test": {"notes": "two\nlines\tand a tab"}})
    assert r.status_code == 201, r.text
    assert r.json()["test"]["notes"] == "two\nlines\tand a tab"
    r = lab.client.post("/api/runs", headers=admin, json={
        "recipe": SHORT, "test": {"notes": "carriage\r\nreturn"}})
    assert r.status_code == 422
    assert r.json()["detail"][0]["msg"].endswith("; line breaks and tabs are allowed")


QUERIES = [("/api/runs", "q"), ("/api/runs", "material"), ("/api/runs", "tag"),
           ("/api/runs", "lubricant"), ("/api/audit", "actor"), ("/api/audit", "action")]
"""The free-text query parameters: the searches and filters."""


@pytest.mark.parametrize("char", REFUSED)
def test_every_free_text_query_refuses_the_same_characters_naming_the_parameter(lab, char):
    for url, name in QUERIES:
        r = lab.client.get(url, params={name: f"a{char}b"}, headers=lab.token("ada"))
        assert r.status_code == 422, (url, name, r.text)
        (error,) = r.json()["detail"]
        assert error["loc"] == ["query", name], error
        assert error["type"] == "unprintable", error
        assert error["msg"].startswith("must not contain the control or format character "
                                       + REFUSED[char]), error


def test_every_free_text_query_takes_letters_of_any_script(lab):
    for url, name in QUERIES:
        r = lab.client.get(url, params={name: ACCEPTED[:40]}, headers=lab.token("ada"))
        assert r.status_code == 200, (url, name, r.text)
