"""cosim.scenario.limits: the nesting scan counts brackets outside TOML strings and comments only; the
CSV and XML number readers take what those formats define and nothing float() adds; the
lock file's reader refuses what cosim did not write."""

from __future__ import annotations

import os
import tomllib

import pytest

from cosim.observer import locks
from cosim.scenario import limits
from cosim.scenario.schema import ScenarioError


@pytest.mark.parametrize(
    "text",
    [
        'a = "' + "[" * 100 + '"',
        "a = '" + "{" * 100 + "'",
        'a = """\n' + "[" * 100 + '\n"""',
        "a = '''\n" + "[" * 100 + "\n'''",
        'a = "\\"' + "[" * 100 + '"',  # an escaped quote does not end the string
        "# " + "[" * 100 + "\na = 1",
        '"k[[[[" = 1\n[t]\nb = [[1], [2]]\n[[arr]]\nc = {d = {e = [1]}}',
    ],
)
def test_brackets_in_strings_and_comments_are_not_nesting(text):
    tomllib.loads(text)  # valid TOML
    limits.check_toml_nesting(text, "f.toml", limit=4)


@pytest.mark.parametrize(
    "text, line",
    [
        ("a = " + "[" * 5 + "]" * 5, 1),
        ("x = 1\ny = 2\na = " + "{b = " * 5 + "1" + "}" * 5, 3),
        ('s = "]]]]"\na = [[[[[1]]]]]', 2),  # closing brackets in a string do not count down
    ],
)
@pytest.mark.rule("reader-size-limits")
def test_nesting_past_the_limit_is_refused_naming_the_line(text, line):
    with pytest.raises(
        ScenarioError,
        match=rf"f\.toml: line {line}: .*more than 4 deep; "
        rf"allowed: at most 4 levels",
    ):
        limits.check_toml_nesting(text, "f.toml", limit=4)


def test_the_default_limit_holds_every_scenario_and_study_of_the_project():
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    for p in [*root.glob("scenarios/*.toml"), *root.glob("studies/*.toml")]:
        limits.check_toml_nesting(p.read_text(), str(p))


@pytest.mark.parametrize(
    "text, value",
    [("1", 1.0), ("-0.5", -0.5), ("+2.5e-3", 2.5e-3), (".5", 0.5), ("5.", 5.0), ("1E3", 1000.0)],
)
@pytest.mark.rule("reader-number-syntax")
def test_csv_numbers(text, value):
    assert limits.csv_number(text) == value


@pytest.mark.parametrize(
    "text",
    [
        "1_000",
        " 1",
        "1 ",
        "",
        "infinity",
        "inf",
        "-inf",
        "nan",
        "0x10",
        "1e400",
        "1,5",
        "١",
        "1e",
        "e3",
        "--1",
    ],
)
@pytest.mark.rule("reader-number-syntax")
def test_not_csv_numbers(text):
    assert limits.csv_number(text) is None


@pytest.mark.rule("reader-number-syntax")
def test_xml_double_and_integer():
    assert limits.xml_double(" 0.5 ") == 0.5  # XML Schema collapses the blanks
    assert limits.xml_double("-INF") == float("-inf")
    assert limits.xml_double("NaN") != limits.xml_double("NaN")
    for bad in ("1_0", "infinity", "inf", "nan", "0x1"):
        assert limits.xml_double(bad) is None, bad
    assert limits.xml_integer(" -3 ") == -3
    for bad in ("1_0", "1.0", "0x1", ""):
        assert limits.xml_integer(bad) is None, bad


@pytest.mark.rule("reader-size-limits")
def test_expression_length():
    limits.check_expression_length("a.b + 1", "x")
    with pytest.raises(ScenarioError, match=r"x: expr of 1001 characters; allowed: at most 1000"):
        limits.check_expression_length("1" * 1001, "x")


@pytest.mark.parametrize(
    "content, pid", [(b"123 cosim run\n", 123), (b"", None), (b"7 cosim sweep", 7)]
)
@pytest.mark.rule("reader-lock-file")
def test_a_lock_written_by_cosim_is_read(tmp_path, content, pid):
    (tmp_path / locks.LOCK_FILE).write_bytes(content)
    assert locks.holder(tmp_path) == pid


@pytest.mark.parametrize(
    "content",
    [b"abc", b"123", b"-1 x\n", b"1 x\n2 y\n", b"9" * 11 + b" x", b"1 " + b"x" * 300, b"\xff\xfe"],
)
@pytest.mark.rule("reader-lock-file")
def test_a_lock_not_written_by_cosim_is_refused_and_left(tmp_path, content):
    lock = tmp_path / locks.LOCK_FILE
    lock.write_bytes(content)
    with pytest.raises(locks.LockedError, match="not a lock written by cosim"):
        locks.acquire(tmp_path)
    assert lock.read_bytes() == content
    assert locks.holder(tmp_path) is None
    locks.release(tmp_path)  # not ours: left as it is
    assert lock.read_bytes() == content


@pytest.mark.rule("reader-lock-file")
def test_a_fifo_lock_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / locks.LOCK_FILE)
    with pytest.raises(locks.LockedError, match="the lock file is a FIFO"):
        locks.acquire(tmp_path)
