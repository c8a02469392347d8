"""The rules every reader and refusal follows (docs/master.md, "The rules every reader and
refusal follows"), one table row per rule and per way of breaking it: what ``cosim check``
refuses equals what ``cosim run`` refuses; nesting, expression, field and line lengths have
limits; numbers that must be finite are, in every format, and no conversion makes them
infinite; CSV numbers are read as CSV readers elsewhere read them; the lock file and the
output directory are checked before use; a journal line that cannot be read is reported and
never counted; a refusal writes nothing."""

from __future__ import annotations

import json
import os
import re
import stat
import zipfile
from pathlib import Path

import pytest

from tests.hostile.corpus import PAPER, REPO, Case, check, cosim, ensure_paper_fmus

PLANT_FMU = REPO / "build" / "fmus" / "BiglidePlant.fmu"
OUT = "{tmp}/out"


# --------------------------------------------------------------------------------------
# inputs


def _scenario(tmp: Path, edit=lambda text: text, name: str = "s.toml") -> Path:
    """paper.toml copied into ``tmp`` (its FMU paths made absolute) and edited."""
    text = PAPER.read_text().replace('"../build/', f'"{REPO}/build/')
    p = tmp / name
    p.write_text(edit(text))
    return p


def _study(tmp: Path, body: str, name: str = "study.toml") -> Path:
    p = tmp / name
    p.write_text(f'[study]\nscenario = "{PAPER}"\nname = "t"\n{body}')
    return p


DEEP = 50_000


def deep_scenario(tmp):
    _scenario(
        tmp,
        lambda t: t.replace(
            'description = "', "deep = " + "[" * DEEP + "]" * DEEP + '\ndescription = "'
        ),
        "deep.toml",
    )


def deep_study(tmp):
    _study(
        tmp,
        '[base]\n"simulation.duration" = 0.01\n"plant.delta_m" = ' + "[" * DEEP + "]" * DEEP + "\n",
        "deep.toml",
    )


def deep_inline_tables(tmp):
    _scenario(
        tmp,
        lambda t: t.replace(
            'description = "', "deep = " + "{a = " * DEEP + "1" + "}" * DEEP + '\ndescription = "'
        ),
        "deep.toml",
    )


def shallow_in_strings(tmp):
    # brackets inside strings and comments are not nesting: this file is valid
    _scenario(
        tmp,
        lambda t: t.replace(
            'description = "', "# " + "[" * 100 + "\n" + 'description = "' + "[" * 100 + "{" * 100
        ),
        "shallow.toml",
    )


def no_x(tmp):
    # plant.x not recorded (the stop condition's box needs q1, q2 only)
    _scenario(tmp, lambda t: t.replace('"plant.x", ', ""), "norec.toml")


def _deep_json(directory: Path, name: str) -> None:
    directory.mkdir()
    (directory / name).write_text("[" * DEEP + "]" * DEEP)


def nan_scenario(tmp):
    _scenario(tmp, lambda t: t.replace("x0 = 0.1165", "x0 = nan"), "nan.toml")


def long_expression(tmp):
    terms = " + ".join(["plant.m_a"] * 200_000)
    _study(
        tmp,
        '[base]\n"simulation.duration" = 0.01\n"plant.m_L1" = 0.104\n'
        f'"plant.k_t" = {{expr = "{terms}"}}\n',
        "expr.toml",
    )


def relative_overflow(tmp):
    # a finite nominal value near the largest float: nominal * (1 + offset) overflows
    _scenario(tmp, lambda t: t.replace("delta_m = 0.0 ", "k_t = 1.7e308\ndelta_m = 0.0 "))
    (tmp / "rel.toml").write_text(
        '[study]\nscenario = "s.toml"\nname = "t"\n[base]\n"simulation.duration" = 0.01\n'
        "[random]\nsamples = 4\nseed = 1\n"
        'parameters = { "plant.k_t" = { relative_uniform = 0.5 } }\n'
    )


def _csv(tmp: Path, text: str, name: str = "in.csv") -> None:
    (tmp / name).write_text(text)


def csv_cases():
    rows = []
    for ident, text, pattern in [
        (
            "csv-header-field-over-128KiB",
            "time," + "G" * 200_000 + "\n0,1\n",
            r"in\.csv: line 1: a field of 200000 characters; allowed: at most 65536",
        ),
        (
            "csv-line-over-limit",
            "time,Gamma1\n" + "0," + "1" * (1 << 21) + "\n",
            r"in\.csv: line 2: longer than 1048576 characters; allowed: at most 1048576",
        ),
        (
            "csv-number-underscore",
            "time,Gamma1\n0,1_000\n1,2\n",
            r"line 2, Gamma1: '1_000' is not a number; allowed: finite decimal",
        ),
        ("csv-number-blanks", "time,Gamma1\n0, 1 \n1,2\n", r"line 2, Gamma1: ' 1 ' is not a"),
        (
            "csv-number-infinity",
            "time,Gamma1\n0,infinity\n1,2\n",
            r"line 2, Gamma1: 'infinity' is not a",
        ),
        ("csv-number-hex", "time,Gamma1\n0,0x10\n1,2\n", r"line 2, Gamma1: '0x10' is not a"),
        ("csv-number-nan", "time,Gamma1\n0,nan\n1,2\n", r"line 2, Gamma1: 'nan' is not a"),
        (
            "csv-number-too-large",
            "time,Gamma1\n0,1e400\n1,2\n",
            r"line 2, Gamma1: '1e400' is not a",
        ),
        (
            "csv-line-numbers-count-blank-lines",
            "time,Gamma1\n\n0,1\n\n1,x\n",
            r"in\.csv: line 5, Gamma1: 'x' is not a number",
        ),
        ("csv-time-inf", "time,Gamma1\n0,1\ninf,2\n", r"line 3, time: 'inf' is not a"),
        (
            "csv-interpolation-overflow",
            "time,Gamma1\n0,1.5e308\n1,-1.5e308\n",
            r"in\.csv: lines 2-3, Gamma1: .*not finite",
        ),
        (
            "csv-time-span-overflow",
            "time,Gamma1\n-1.5e308,1\n1.5e308,2\n",
            r"in\.csv: lines 2-3, time: .*not finite",
        ),
    ]:
        rows.append(
            Case(
                ident,
                [
                    "run",
                    str(PLANT_FMU),
                    "--input",
                    "{tmp}/in.csv",
                    "--output-dir",
                    OUT,
                    "--no-plots",
                ],
                2,
                pattern,
                prepare=lambda tmp, text=text: _csv(tmp, text),
                absent=[OUT],
            )
        )
    return rows


def _ssd(tmp: Path, value: str, inline: bool, kind: str = "Real", name: str = "delta_m") -> None:
    """The paper's system exported as an SSD directory (its FMUs beside it) with the plant's
    ``name`` (an ``ssv:KIND``) set to the text ``value``: in its SSV file, or (``inline``)
    in the SSD itself, an ``ssd:ParameterValues`` of the same parameter set."""
    p = cosim("export-ssp", PAPER, "--output", tmp / "sys.ssp", "-q")
    assert p.returncode == 0, p.stderr
    with zipfile.ZipFile(tmp / "sys.ssp") as z:
        z.extractall(tmp / "sys")
    (tmp / "sys.ssp").unlink()
    ssv = tmp / "sys" / "resources" / ("trajectory.ssv" if name == "direction" else "plant.ssv")
    text, n = re.subn(
        rf'(name="{name}">\s*<ssv:{kind} value=")[^"]*"', rf'\g<1>{value}"', ssv.read_text()
    )
    assert n == 1, text
    ssv.write_text(text)
    if inline:
        ssd = tmp / "sys" / "SystemStructure.ssd"
        body = text.split("?>", 1)[1]
        binding = (
            f'<ssd:ParameterBinding type="application/x-ssp-parameter-set">'
            f"<ssd:ParameterValues>{body}</ssd:ParameterValues></ssd:ParameterBinding>"
        )
        new, n = re.subn(
            rf'<ssd:ParameterBinding [^>]*source="resources/{ssv.name}" />',
            lambda m: binding,
            ssd.read_text(),
        )
        assert n == 1
        ssd.write_text(new)
        ssv.unlink()


def ssp_cases():
    rows = []
    for ident, value, pattern in [
        ("nan", "NaN", r"parameter delta_m: 'NaN' is not finite"),
        ("inf", "-INF", r"parameter delta_m: '-INF' is not finite"),
        ("underscore", "1_0", r"parameter delta_m: '1_0' is not a number"),
        ("infinity-word", "infinity", r"parameter delta_m: 'infinity' is not a number"),
        ("too-large", "1e999", r"parameter delta_m: '1e999' is not finite"),
    ]:
        for inline in (False, True):
            rows.append(
                Case(
                    f"{'ssd-inline' if inline else 'ssv'}-real-{ident}",
                    ["run", "{tmp}/sys/SystemStructure.ssd", "--output-dir", OUT],
                    2,
                    pattern,
                    prepare=lambda tmp, v=value, i=inline: _ssd(tmp, v, i),
                    absent=[OUT],
                )
            )
    rows.append(
        Case(
            "ssv-integer-underscore",
            ["check", "{tmp}/sys/SystemStructure.ssd"],
            2,
            r"parameter direction: '1_0' is not an integer",
            prepare=lambda tmp: _ssd(tmp, "1_0", False, "Integer", "direction"),
        )
    )
    rows.append(
        Case(
            "ssv-real-blanks-allowed",
            ["check", "{tmp}/sys/SystemStructure.ssd"],
            0,
            "valid",
            prepare=lambda tmp: _ssd(tmp, " 0.5 ", False),
        )
    )
    return rows


def _lock(kind: str):
    def prepare(tmp):
        out = tmp / "out"
        out.mkdir()
        lock = out / ".cosim.lock"
        if kind == "directory":
            lock.mkdir()
        elif kind == "fifo":
            os.mkfifo(lock)
        elif kind == "garbage":
            lock.write_bytes(b"\x00\xffnot a pid\n")
        elif kind == "huge-pid":
            lock.write_text("99999999999999999999999 cosim run\n")
        elif kind == "symlink":
            (tmp / "elsewhere").write_text("12 cosim run\n")
            lock.symlink_to(tmp / "elsewhere")
        elif kind == "dead":  # above Linux's largest PID (2**22): no such process
            lock.write_text("4194304 cosim run\n")
        elif kind == "empty":  # a process killed between creating and writing it
            lock.write_text("")
        elif kind == "unreadable":
            lock.write_text(f"{os.getpid()} cosim run\n")
            lock.chmod(0)

    return prepare


def _untouched(kind: str):
    def after(tmp, proc):
        lock = tmp / "out" / ".cosim.lock"
        if kind == "directory":
            assert lock.is_dir()
        elif kind == "fifo":
            assert stat.S_ISFIFO(os.lstat(lock).st_mode)
        elif kind == "symlink":
            assert lock.is_symlink() and (tmp / "elsewhere").read_text() == "12 cosim run\n"
        else:
            assert lock.exists()
        assert not (tmp / "out" / "metrics.json").exists()

    return after


def lock_cases():
    rows = []
    for kind, pattern in [
        ("directory", r"out/\.cosim\.lock: the lock file is a directory, not a regular file"),
        ("fifo", r"out/\.cosim\.lock: the lock file is a FIFO, not a regular file"),
        ("symlink", r"out/\.cosim\.lock: the lock file is a symbolic link, not a regular"),
        ("garbage", r"out/\.cosim\.lock: not a lock written by cosim"),
        ("huge-pid", r"out/\.cosim\.lock: not a lock written by cosim"),
    ]:
        rows.append(
            Case(
                f"lock-{kind}",
                ["run", "-d", "0.01", "--no-plots", "--output-dir", OUT],
                2,
                pattern,
                prepare=_lock(kind),
                after=_untouched(kind),
                timeout=60,
            )
        )
    return rows


def out_is(kind: str):
    def prepare(tmp):
        if kind == "file":
            (tmp / "out").write_text("a file")
        elif kind == "fifo":
            os.mkfifo(tmp / "out")
        elif kind == "parent-file":
            (tmp / "f").write_text("a file")

    return prepare


def _controller_model_reported(tmp, proc):
    m = json.loads((tmp / "out" / "metrics.json").read_text())
    assert m["IAE"] > 0 and m["max_radial_error"] > 0, m
    assert m["controller_model"]["m1"] == 0.9, m
    assert m["model_mismatch"] == {"m1": {"plant": 0.804, "controller": 0.9}}, m
    assert "postprocess_errors" not in m, m


def _paper_has_no_mismatch(tmp, proc):
    m = json.loads((tmp / "out" / "metrics.json").read_text())
    assert m["model_mismatch"] == {}, m
    assert m["controller_model"]["m1"] == 0.804, m


def _journal(tmp):
    """A one-run study run once, then lines appended to its journal: unreadable ones and a row
    of a run the study does not have."""
    _study(tmp, '[base]\n"simulation.duration" = 0.01\n[grid]\n"options.payload" = [0.0]\n')
    p = cosim(
        "sweep",
        tmp / "study.toml",
        "--serial",
        "--no-plots",
        "-q",
        "--output-dir",
        tmp / "sw",
        cwd=tmp,
    )
    assert p.returncode == 0, p.stderr
    journal = tmp / "sw" / "runs.jsonl"
    rows = journal.read_text().splitlines()
    assert len(rows) == 1
    foreign = dict(json.loads(rows[0]), run_id="not-a-run-of-this-study")
    with open(journal, "a") as f:
        f.write("{not json\n[1, 2]\n" + json.dumps(foreign) + "\n" + '{"status": "ok"}\n')


def _journal_not_counted(tmp, proc):
    for n in (2, 3, 4, 5):
        assert re.search(rf"runs\.jsonl: line {n}: ", proc.stderr), proc.stderr
    assert "1 runs, 1 already done, 0 to run" in proc.stderr, proc.stderr
    table = (tmp / "sw" / "sweep.csv").read_text()
    assert "not-a-run-of-this-study" not in table and len(table.splitlines()) == 2, table


CASES = [
    # ---- check equals run
    Case(
        "run-controller-model-differs",
        [
            "run",
            "--set",
            "controller.m1=0.9",
            "-d",
            "0.02",
            "--no-plots",
            "-q",
            "--output-dir",
            OUT,
        ],
        0,
        exists=["{tmp}/out/metrics.json"],
        after=_controller_model_reported,
    ),
    Case(
        "run-paper-no-mismatch",
        ["run", "-d", "0.01", "--no-plots", "-q", "--output-dir", OUT],
        0,
        after=_paper_has_no_mismatch,
    ),
    Case("check-controller-model-differs", ["check", "--set", "controller.m1=0.9"], 0, "valid"),
    Case(
        "check-plant-masses-inconsistent",
        ["check", "--set", "plant.m1=0.9"],
        2,
        r"plant: initialization failed: .*m1=0\.9 kg: must equal m_a \+ m_L1",
    ),
    Case(
        "run-plant-masses-inconsistent",
        ["run", "--set", "plant.m1=0.9", "--output-dir", OUT],
        2,
        r"plant: initialization failed: .*m1=0\.9 kg: must equal m_a \+ m_L1",
        absent=[OUT],
    ),
    Case(
        "check-controller-mass-below-actuator",
        ["check", "--set", "controller.m1=0.5"],
        2,
        r"controller: initialization failed: .*m_L1",
    ),
    # a hook that reads columns the scenario does not record failed after the whole run
    Case(
        "check-metrics-hook-without-its-columns",
        ["check", "{tmp}/norec.toml"],
        2,
        r"postprocess\.hooks: 'biglide\.metrics:hook' reads plant\.x, which \[record\] does "
        r"not hold; allowed: record it, or leave the hook out",
        prepare=lambda tmp: no_x(tmp),
    ),
    Case(
        "run-metrics-hook-without-its-columns",
        ["run", "{tmp}/norec.toml", "--output-dir", OUT],
        2,
        r"postprocess\.hooks: 'biglide\.metrics:hook' reads plant\.x",
        prepare=lambda tmp: no_x(tmp),
        absent=[OUT],
    ),
    # ---- a reader refuses a path that is not a regular file, and never blocks
    Case(
        "scenario-is-a-fifo",
        ["check", "{tmp}/s.toml"],
        2,
        r"scenario file .*s\.toml: is a FIFO; allowed: a regular file",
        prepare=lambda tmp: os.mkfifo(tmp / "s.toml"),
        timeout=20,
    ),
    Case(
        "scenario-is-a-fifo-run",
        ["run", "{tmp}/s.toml", "--output-dir", OUT],
        2,
        r"scenario file .*s\.toml: is a FIFO",
        prepare=lambda tmp: os.mkfifo(tmp / "s.toml"),
        absent=[OUT],
        timeout=20,
    ),
    Case(
        "study-is-a-fifo",
        ["sweep", "{tmp}/study.toml", "--output-dir", OUT],
        2,
        r"study file .*study\.toml: is a FIFO; allowed: a regular file",
        prepare=lambda tmp: os.mkfifo(tmp / "study.toml"),
        absent=[OUT],
        timeout=20,
    ),
    # ---- nesting depth
    Case(
        "scenario-nested-deep-run",
        ["run", "{tmp}/deep.toml", "--output-dir", OUT],
        2,
        r"deep\.toml: line \d+: arrays and inline tables nested more than 64 deep; allowed: "
        r"at most 64",
        prepare=deep_scenario,
        absent=[OUT],
    ),
    Case(
        "scenario-nested-deep-check",
        ["check", "{tmp}/deep.toml"],
        2,
        r"deep\.toml: line \d+: .*nested more than 64 deep",
        prepare=deep_scenario,
    ),
    Case(
        "scenario-inline-tables-deep",
        ["check", "{tmp}/deep.toml"],
        2,
        r"deep\.toml: line \d+: .*nested more than 64 deep",
        prepare=deep_inline_tables,
    ),
    Case(
        "scenario-brackets-in-strings",
        ["check", "{tmp}/shallow.toml"],
        0,
        "valid",
        prepare=shallow_in_strings,
    ),
    Case(
        "study-nested-deep",
        ["sweep", "{tmp}/deep.toml", "--output-dir", OUT],
        2,
        r"deep\.toml: line \d+: .*nested more than 64 deep",
        prepare=deep_study,
        absent=[OUT],
    ),
    Case(
        "set-value-nested-deep",
        ["check", "--set", "plant.delta_m=" + "[" * DEEP + "]" * DEEP],
        2,
        r"--set plant\.delta_m=\[\[.*nested more than 64 deep",
    ),
    Case(
        "option-value-nested-deep",
        ["check", "-o", "payload=" + "[" * DEEP + "]" * DEEP],
        2,
        r"--payload \[\[.*nested more than 64 deep",
    ),
    # JSON the commands read back from an output directory, nested past the reader's depth
    Case(
        "earlier-metrics-json-nested-deep",
        ["run", "-d", "0.01", "--no-plots", "-q", "--output-dir", OUT],
        0,
        prepare=lambda tmp: _deep_json(tmp / "out", "metrics.json"),
        exists=["{tmp}/out/results.csv"],
    ),
    Case(
        "study-manifest-nested-deep",
        ["sweep", "{tmp}/study.toml", "--output-dir", OUT],
        2,
        r"holds the results of a different study",
        prepare=lambda tmp: (
            [
                _deep_json(tmp / "out", "study.json"),
                _study(tmp, '[grid]\n"options.payload" = [0.0]\n'),
            ]
            and None
        ),
    ),
    Case(
        "study-manifest-not-an-object",
        ["sweep", "{tmp}/study.toml", "--output-dir", OUT],
        2,
        r"holds the results of a different study",
        prepare=lambda tmp: (
            [
                (tmp / "out").mkdir(),
                (tmp / "out" / "study.json").write_text("[1]"),
                _study(tmp, '[grid]\n"options.payload" = [0.0]\n'),
            ]
            and None
        ),
    ),
    # ---- expression length
    Case(
        "study-expression-long",
        ["sweep", "{tmp}/expr.toml", "--output-dir", OUT],
        2,
        r"base\.'plant\.k_t'.*expr of \d+ characters; allowed: at most 1000 characters",
        prepare=long_expression,
        absent=[OUT],
    ),
    # ---- finite numbers: TOML, conversions
    Case(
        "toml-parameter-nan",
        ["check", "{tmp}/nan.toml"],
        2,
        r"fmus\.plant\.parameters\.x0 = nan.*not finite",
        prepare=lambda tmp: nan_scenario(tmp),
    ),
    Case(
        "set-parameter-inf",
        ["check", "--set", "controller.omega=inf"],
        2,
        r"fmus\.controller\.parameters\.omega = inf: not finite; allowed: a finite number",
    ),
    Case(
        "study-grid-inf",
        ["sweep", "{tmp}/study.toml", "--dry-run"],
        2,
        r"grid\.'plant\.k_t'\[1\]: inf is not finite",
        prepare=lambda tmp: _study(tmp, '[grid]\n"plant.k_t" = [1.0, inf]\n') and None,
    ),
    Case(
        "study-relative-overflow",
        ["sweep", "{tmp}/rel.toml", "--dry-run"],
        2,
        r"random\.parameters\.'plant\.k_t' \(relative_uniform = 0\.5\): 1\.7e\+308 x \(1 \+ "
        r"[0-9.]+\) is not finite",
        prepare=relative_overflow,
    ),
    *csv_cases(),
    *ssp_cases(),
    # ---- lock file and output directory
    *lock_cases(),
    Case(
        "out-is-a-file",
        ["run", "-d", "0.01", "--output-dir", OUT],
        2,
        r"out is not writable: it is a file",
        prepare=out_is("file"),
        after=lambda tmp, p: (tmp / "out").read_text() == "a file" or pytest.fail("changed"),
    ),
    Case(
        "out-is-a-fifo",
        ["run", "-d", "0.01", "--output-dir", OUT],
        2,
        r"output directory .*out is not writable: it is a FIFO",
        prepare=out_is("fifo"),
        after=lambda tmp, p: stat.S_ISFIFO(os.lstat(tmp / "out").st_mode) or pytest.fail(),
    ),
    Case(
        "sweep-out-is-a-fifo",
        ["sweep", "{tmp}/study.toml", "--output-dir", OUT],
        2,
        r"out is not writable: it is a FIFO",
        prepare=lambda tmp: (
            [out_is("fifo")(tmp), _study(tmp, '[grid]\n"options.payload" = [0.0]\n')] and None
        ),
        after=lambda tmp, p: stat.S_ISFIFO(os.lstat(tmp / "out").st_mode) or pytest.fail(),
    ),
    Case(
        "lock-of-a-dead-process",
        ["run", "-d", "0.01", "--no-plots", "-q", "--output-dir", OUT],
        0,
        r"taking over the stale lock .*process 4194304 is "
        r"gone",
        prepare=_lock("dead"),
        absent=["{tmp}/out/.cosim.lock"],
        exists=["{tmp}/out/metrics.json"],
    ),
    Case(
        "lock-empty",
        ["run", "-d", "0.01", "--no-plots", "-q", "--output-dir", OUT],
        0,
        r"taking over the stale lock",
        prepare=_lock("empty"),
        absent=["{tmp}/out/.cosim.lock"],
        exists=["{tmp}/out/metrics.json"],
    ),
    Case(
        "out-under-a-file",
        ["run", "-d", "0.01", "--output-dir", "{tmp}/f/out"],
        2,
        r"f is a file, not a directory",
        prepare=out_is("parent-file"),
    ),
    # ---- the journal
    Case(
        "journal-bad-lines",
        ["sweep", "{tmp}/study.toml", "--serial", "--no-plots", "--output-dir", "{tmp}/sw"],
        0,
        r"runs\.jsonl: line 2: ",
        prepare=_journal,
        after=_journal_not_counted,
    ),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
@pytest.mark.rule(
    "reader-finite", "reader-journal", "reader-regular-file", "master-record-requirements"
)
def test_rule(case, tmp_path):
    ensure_paper_fmus()
    if "unreadable" in case.id and os.geteuid() == 0:
        pytest.skip("root reads any file")
    check(case, tmp_path)


# --------------------------------------------------------------------------------------
# a refusal writes nothing


REFUSALS = [
    ["run", "{tmp}/deep.toml"],
    ["run", "--set", "plant.m1=0.9"],
    ["run", "--set", "plant.nope=1"],
    ["run", "-d", "-1"],
    ["run", str(PLANT_FMU), "--input", "{tmp}/in.csv"],
    ["run", "{tmp}/nan.toml"],
    ["sweep", "{tmp}/deep.toml"],
    ["sweep", "{tmp}/expr.toml"],
]


@pytest.mark.parametrize("out", ["out", "new/deeper/out"])
@pytest.mark.rule("reader-refusal-writes-nothing")
def test_a_refusal_writes_nothing(tmp_path, out):
    """Several refusals into one output directory (and one whose parents do not exist
    either): it never appears, no lock or temporary file is left in the case's directory,
    and the temporary directory ($TMPDIR) is left empty."""
    ensure_paper_fmus()
    deep_scenario(tmp_path)
    long_expression(tmp_path)
    _csv(tmp_path, "time,Gamma1\n0,1_000\n1,2\n")
    nan_scenario(tmp_path)
    scratch = tmp_path / "tmpdir"
    scratch.mkdir()
    before = sorted(p.name for p in tmp_path.iterdir())
    for argv in REFUSALS:
        argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
        p = cosim(
            *argv,
            "--output-dir",
            tmp_path / out,
            cwd=tmp_path,
            timeout=120,
            env={"TMPDIR": str(scratch)},
        )
        assert p.returncode == 2 and "Traceback" not in p.stderr, (argv, p.stderr[-2000:])
        assert not (tmp_path / out).exists(), argv
        assert sorted(p.name for p in tmp_path.iterdir()) == before, argv
        assert not list(scratch.iterdir()), (argv, list(scratch.iterdir()))


# --------------------------------------------------------------------------------------
# check equals run: the same refusal, word for word


SAME_REFUSAL = [
    ["--set", "plant.m1=0.9"],  # the plant FMU refuses it at initialization
    ["--set", "controller.m1=0.5"],  # the controller's model has no slider mass left
    ["--set", "trajectory.period=0.0"],
    ["--set", "plant.nope=1"],
    ["--set", "controller.omega=nan"],
    ["-d", "-1"],
    ["{tmp}/deep.toml"],
    ["{tmp}/nan.toml"],
    ["{tmp}/norec.toml"],
]


@pytest.mark.parametrize("argv", SAME_REFUSAL, ids=lambda a: " ".join(a)[:40])
@pytest.mark.rule("reader-check-as-run")
def test_check_refuses_what_run_refuses_with_the_same_message(tmp_path, argv):
    ensure_paper_fmus()
    deep_scenario(tmp_path)
    nan_scenario(tmp_path)
    no_x(tmp_path)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    checked = cosim("check", *argv, cwd=tmp_path, timeout=120)
    ran = cosim(
        "run", *argv, "--no-plots", "--output-dir", tmp_path / "out", cwd=tmp_path, timeout=120
    )
    for p in (checked, ran):
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    first = [line for line in checked.stderr.splitlines() if line.startswith("cosim: error:")]
    assert first and first == [
        line for line in ran.stderr.splitlines() if line.startswith("cosim: error:")
    ], (checked.stderr, ran.stderr)
    assert not (tmp_path / "out").exists()


@pytest.mark.rule("reader-check-as-run")
def test_check_initializes_the_fmus_and_writes_nothing(tmp_path):
    """`cosim check` loads and initializes the FMUs (so that it refuses what a run would):
    it leaves no file behind, in the current directory or in $TMPDIR."""
    ensure_paper_fmus()
    scratch = tmp_path / "tmpdir"
    scratch.mkdir()
    p = cosim("check", cwd=tmp_path, env={"TMPDIR": str(scratch)})
    assert p.returncode == 0 and "valid" in p.stdout, p.stderr
    assert [q.name for q in tmp_path.iterdir()] == ["tmpdir"] and not list(scratch.iterdir())
