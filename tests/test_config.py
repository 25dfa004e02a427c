"""The one YAML dialect of specs and ``--set``: YAML 1.2 integers, the forms YAML 1.1 reads
otherwise refused, and no value changed without a word, whatever scalar a user types."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from codesign.config import load_yaml_text, parse_assignments
from codesign.errors import UserError
from codesign.study.spec import load_spec

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.yaml"
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: Integers as YAML 1.2's core schema writes them (and 0b binary): what Python's int(text, 0) reads.
YAML12_INT = re.compile(r"^[-+]?(?:0|[1-9][0-9]*|0x[0-9a-fA-F]+|0o[0-7]+|0b[01]+)$")


@st.composite
def integer_texts(draw) -> str:
    """An integer written in one of YAML 1.1's forms or 1.2's: decimal, leading zeros (1.1 octal),
    0o/0x/0b, base 60, digit separators, signs."""
    n = draw(st.integers(min_value=0, max_value=10**6))
    form = draw(st.sampled_from(["dec", "zeros", "0o", "0x", "0b", "sexagesimal", "underscore"]))
    body = {"dec": str(n), "zeros": "0" * draw(st.integers(1, 3)) + str(n), "0o": f"0o{n:o}", "0x": f"0x{n:x}",
            "0b": f"0b{n:b}", "sexagesimal": f"{n // 60}:{n % 60:02d}",
            "underscore": f"{n:_}"}[form]
    return draw(st.sampled_from(["", "-", "+"])) + body


def _expected_int(text: str) -> int | None:
    """The value YAML 1.2 gives ``text``, where both dialects agree on an integer (else None)."""
    plain = text.replace("_", "")
    return int(plain, 0) if YAML12_INT.match(plain) else None


@SETTINGS
@given(integer_texts())
def test_an_integer_is_read_as_yaml_1_2_reads_it_or_refused(text):
    try:
        value = parse_assignments([f"n={text}"])["n"]
    except UserError as exc:
        assert "\n" not in str(exc) and "--set n" in str(exc)
        assert _expected_int(text) is None or text.lstrip("+-").startswith("0") and text.lstrip("+-") != "0", text
        return
    expected = _expected_int(text)
    assert expected is not None and value == expected and not isinstance(value, bool), (text, value)


@SETTINGS
@given(integer_texts())
def test_a_spec_integer_from_the_command_line_is_never_changed(text):
    try:
        spec = load_spec(QUICK, [f"n_trials={text}"])
    except UserError as exc:
        assert "\n" not in str(exc)
        return
    assert spec.n_trials == _expected_int(text), text


#: Names a spec takes, YAML's indicators and words, and any unicode.
TEXT = (st.text("abcxyz019._- #&!*:[]{},'\"|>%@`?~é", min_size=1, max_size=20)
        | st.sampled_from(["yes", "no", "on", "null", "~", "1e3", "0x1f", ".inf", "a #b", "&a x", "!!str x"])
        | st.text(st.characters(codec="utf-8", exclude_categories=("Cs", "Cc")), min_size=1, max_size=300))


@SETTINGS
@given(TEXT)
def test_a_name_is_taken_as_typed_or_refused(text):
    """Unicode, long strings, YAML's special words and punctuation: the study's name is the text,
    or one line says why not (never a number, a list or a comment-stripped prefix of it)."""
    try:
        spec = load_spec(QUICK, [f"name={text}"])
    except UserError as exc:
        assert "\n" not in str(exc)
        return
    assert spec.name == text.strip(), (text, spec.name)  # outer blanks are the shell's, not the name's


@pytest.mark.parametrize("text, value", [("12", 12), ("0x10", 16), ("0o17", 15), ("0b11", 3), ("1_000", 1000),
                                         ("-7", -7), ("1e3", 1000.0), ("'012'", "012"), ("0", 0)])
def test_yaml_1_2_forms_read(text, value):
    assert load_yaml_text(text) == value and type(load_yaml_text(text)) is type(value)


@pytest.mark.parametrize("text", ["012", "-012", "1:00", "1:30.5", "0_12", "08"])
def test_yaml_1_1_only_forms_are_refused(text):
    with pytest.raises(UserError, match="n_trials"):
        parse_assignments([f"n_trials={text}"])
