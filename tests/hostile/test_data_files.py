"""Data files run no code and write only where asked (docs/master.md, "What a data file may do").

An SSP, an SSD, an SSV, a CSV input and an FMU may come from someone else: a hook one of them
names runs only with ``--allow-hooks`` (or when an installed package registers it); a name
that becomes a path stays one path component; an output that is a FIFO, a device or a
symbolic link is left as it is; an archive is unpacked only within bounds and only if it is one
FMU; a reader never blocks on a FIFO. Each row below is one case, run as a user runs it
(:func:`tests.hostile.corpus.check`); the rows marked ``finding`` failed on the code before
these rules (the others are the same rule on neighbouring inputs).
"""

from __future__ import annotations

import os
import stat
import time
import zipfile
from pathlib import Path

import pytest

from tests.hostile.corpus import REPO, Case, check

FMU: dict[str, Path] = {}
"""the test FMUs (tests/fmus_src), filled by the autouse fixture below"""


@pytest.fixture(autouse=True)
def _test_fmus(test_fmus):
    FMU.update(test_fmus)


# --------------------------------------------------------------------------------------
# inputs

#: imported, it leaves a marker beside itself: the proof that a data file ran code
EVIL = """\
import pathlib
pathlib.Path(__file__).with_name("ran.marker").write_text("imported")


def f(time, values):
    return False


def hook(result, output_dir=None, **_):
    return {}
"""

SSD_HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="x"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:cosim="urn:biglide-cosim:ssp-annotations:1">
"""


def ssd(
    experiment: str = "",
    children: str = "",
    component: str = "clock",
    source: str = "resources/clock.fmu",
    bindings: str = "",
) -> str:
    """An SSD of one clock component; ``experiment``: attributes of ``cosim:Experiment``,
    ``children``: its child elements."""
    return (
        SSD_HEAD
        + f"""  <ssd:System name="x"><ssd:Elements>
    <ssd:Component name="{component}" type="application/x-fmu-sharedlibrary" source="{source}">
      {bindings}
    </ssd:Component>
  </ssd:Elements></ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.01"><ssd:Annotations>
    <ssc:Annotation type="org.biglide-cosim">
      <cosim:Experiment baseStep="1e-3" {experiment}>
        <cosim:Record variable="{component}.t"/>{children}
      </cosim:Experiment>
    </ssc:Annotation>
  </ssd:Annotations></ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
    )


def write_ssp(tmp: Path, text: str, name: str = "x.ssp", fmu: bytes | None = None) -> Path:
    path = tmp / name
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", text)
        z.writestr(
            "resources/clock.fmu", fmu if fmu is not None else FMU["CosimTestClock"].read_bytes()
        )
    return path


def evil(tmp: Path) -> Path:
    (tmp / "evil.py").write_text(EVIL)
    return tmp / "evil.py"


def ssp_naming(experiment: str = "", children: str = "", name: str = "x.ssp"):
    """prepare(): evil.py and an SSP whose annotation names it (``{evil}`` in the text)."""

    def prepare(tmp: Path) -> None:
        path = evil(tmp)
        write_ssp(
            tmp,
            ssd(experiment.replace("{evil}", str(path)), children.replace("{evil}", str(path))),
            name,
        )

    return prepare


def bare_ssd_naming(tmp: Path) -> None:
    path = evil(tmp)
    (tmp / "resources").mkdir()
    (tmp / "resources" / "clock.fmu").write_bytes(FMU["CosimTestClock"].read_bytes())
    (tmp / "x.ssd").write_text(ssd(children=f'<cosim:Postprocess hook="{path}:hook"/>'))


SCENARIO = """\
[simulation]
stop_time = 0.01
base_step = 0.001
{extra}
[fmus.clock]
path = "{clock}"
[record]
variables = ["clock.t"]
"""


def scenario(tmp: Path, extra: str = "", name: str = "s.toml") -> Path:
    path = tmp / name
    path.write_text(SCENARIO.format(extra=extra, clock=FMU["CosimTestClock"].as_posix()))
    return path


def study(tmp: Path, head: str = "", cases: str = "", base: str = "s.toml") -> Path:
    if base.endswith(".toml"):
        scenario(tmp)
    path = tmp / "study.toml"
    grid = "" if cases else '[grid]\n"simulation.stop_time" = [0.01]\n'
    path.write_text(f'[study]\nscenario = "{base}"\n{head}\n{grid}{cases}')
    return path


def fifo(tmp: Path, name: str) -> Path:
    path = tmp / name
    os.mkfifo(path)
    return path


def still_fifo(name: str):
    def after(tmp: Path, p) -> None:
        assert stat.S_ISFIFO(os.lstat(tmp / name).st_mode), f"{name} was replaced"

    return after


def marker_written(tmp: Path, p) -> None:
    assert (tmp / "ran.marker").exists(), "the allowed hook did not run"


# -- FMU archives


def fmu_variant(
    tmp: Path,
    name: str,
    extra: dict[str, bytes] | None = None,
    rename: dict[str, str] | None = None,
    model: str = "CosimTestClock",
) -> Path:
    """A copy of a test FMU with entries renamed and added (entries given twice kept)."""
    path = tmp / name
    with zipfile.ZipFile(FMU[model]) as zi, zipfile.ZipFile(path, "w") as zo:
        for i in zi.infolist():
            zo.writestr((rename or {}).get(i.filename, i.filename), zi.read(i))
        for entry, data in (extra or {}).items():
            zo.writestr(entry, data)
    return path


def model_description() -> bytes:
    return zipfile.ZipFile(FMU["CosimTestClock"]).read("modelDescription.xml")


_BOMB: dict[str, bytes] = {}
_STARTED: dict[str, float] = {}


def bomb_bytes() -> bytes:
    """An FMU of about 4 MB that unpacks to more than 1 GiB: the clock FMU, 3 MB of random
    bytes (stored) and 1 GiB of zeros (deflated to about 1 MB). Built once per test process,
    never kept in the repository."""
    if "fmu" not in _BOMB:
        import io

        buf = io.BytesIO()
        with (
            zipfile.ZipFile(FMU["CosimTestClock"]) as zi,
            zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as zo,
        ):
            for i in zi.infolist():
                zo.writestr(i.filename, zi.read(i))
            zo.writestr(
                "resources/noise.bin", os.urandom(3 << 20), compress_type=zipfile.ZIP_STORED
            )
            chunk = bytes(1 << 20)
            with zo.open("resources/zeros.bin", "w", force_zip64=True) as w:
                for _ in range(1024):
                    w.write(chunk)
        _BOMB["fmu"] = buf.getvalue()
        assert 3 << 20 < len(_BOMB["fmu"]) < 6 << 20, len(_BOMB["fmu"])
    return _BOMB["fmu"]


def bomb(tmp: Path) -> None:
    (tmp / "bomb.fmu").write_bytes(bomb_bytes())
    (tmp / "tmpdir").mkdir()
    _STARTED["t"] = time.monotonic()


def bomb_in_ssp(tmp: Path) -> None:
    write_ssp(tmp, ssd(), fmu=bomb_bytes())
    _STARTED["t"] = time.monotonic()


def quickly(seconds: float):
    """after(): the refusal came within ``seconds`` of the input being ready (unpacking 1 GiB
    and running would take longer; that nothing is unpacked at all:
    test_an_fmu_out_of_bounds_is_never_unpacked)."""

    def after(tmp: Path, p) -> None:
        took = time.monotonic() - _STARTED["t"]
        assert took < seconds, f"refused after {took:.1f} s"

    return after


def registered_ssp(tmp: Path) -> None:
    """An SSP naming hooks this project registers (those its scenarios name, which
    `cosim export-ssp` writes; the metrics hook and the workspace stop condition are left
    out: they read the robot's columns, which this clock system does not record, and are
    refused for that, not for running code)."""
    write_ssp(tmp, ssd(children='<cosim:Plot hook="biglide.plots:hook"/>'), "paper.ssp")


# --------------------------------------------------------------------------------------
# the table

FIFO_TIMEOUT = 20.0
"""a case whose input is a FIFO: the code before these rules blocked on it (the run is ended
by the timeout: a failure)"""

HOOKS = [
    # finding: an SSP's stop condition, a file of any path, was imported and run (exit 0)
    Case(
        "ssp-stop-condition-file",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out"],
        2,
        r"evil\.py:f.*simulation\.stop_condition.*--allow-hooks",
        prepare=ssp_naming('stopCondition="{evil}:f"'),
        absent=["{tmp}/ran.marker", "{tmp}/out"],
    ),
    Case(
        "ssp-postprocess-hook",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out"],
        2,
        r"evil\.py:hook.*postprocess\.hooks.*--allow-hooks",
        prepare=ssp_naming(children='<cosim:Postprocess hook="{evil}:hook"/>'),
        absent=["{tmp}/ran.marker", "{tmp}/out"],
    ),
    Case(
        "ssp-plot-hook",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out"],
        2,
        r"postprocess\.plots.*--allow-hooks",
        prepare=ssp_naming(children='<cosim:Plot hook="{evil}:hook"/>'),
        absent=["{tmp}/ran.marker", "{tmp}/out"],
    ),
    # a module name found on the search path (here the current directory) is code too
    Case(
        "ssp-module-hook-from-cwd",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out"],
        2,
        r"'evil:f'.*--allow-hooks",
        prepare=ssp_naming('stopCondition="evil:f"'),
        absent=["{tmp}/ran.marker", "{tmp}/out"],
    ),
    Case(
        "bare-ssd-hook",
        ["run", "{tmp}/x.ssd", "--output-dir", "{tmp}/out"],
        2,
        r"--allow-hooks",
        prepare=bare_ssd_naming,
        absent=["{tmp}/ran.marker", "{tmp}/out"],
    ),
    Case(
        "ssp-hook-check",
        ["check", "{tmp}/x.ssp"],
        2,
        r"--allow-hooks",
        prepare=ssp_naming(children='<cosim:Postprocess hook="{evil}:hook"/>'),
        absent=["{tmp}/ran.marker"],
    ),
    Case(
        "ssp-hook-export",
        ["export-ssp", "{tmp}/x.ssp", "--output", "{tmp}/y.ssp"],
        2,
        r"--allow-hooks",
        prepare=ssp_naming('stopCondition="{evil}:f"'),
        absent=["{tmp}/ran.marker", "{tmp}/y.ssp"],
    ),
    Case(
        "ssp-hook-sweep",
        ["sweep", "{tmp}/study.toml", "--serial", "-q", "--output-dir", "{tmp}/out"],
        2,
        r"--allow-hooks",
        prepare=lambda tmp: (
            (ssp_naming('stopCondition="{evil}:f"')(tmp), study(tmp, base="x.ssp")) and None
        ),
        absent=["{tmp}/ran.marker", "{tmp}/out"],
    ),
    # allowed on the command line: it runs
    Case(
        "ssp-hooks-allowed",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out", "--allow-hooks", "-q"],
        0,
        prepare=ssp_naming('stopCondition="{evil}:f"', '<cosim:Postprocess hook="{evil}:hook"/>'),
        exists=["{tmp}/ran.marker", "{tmp}/out/metrics.json"],
    ),
    Case(
        "ssp-hooks-allowed-sweep",
        [
            "sweep",
            "{tmp}/study.toml",
            "--serial",
            "-q",
            "--allow-hooks",
            "--output-dir",
            "{tmp}/out",
        ],
        0,
        prepare=lambda tmp: (
            (
                ssp_naming(children='<cosim:Postprocess hook="{evil}:hook"/>')(tmp),
                study(tmp, base="x.ssp"),
            )
            and None
        ),
        exists=["{tmp}/ran.marker", "{tmp}/out/sweep.csv"],
    ),
    # registered by an installed package (this project's pyproject.toml): no option needed
    Case("ssp-registered-hooks", ["check", "{tmp}/paper.ssp"], 0, r"valid", prepare=registered_ssp),
    # a module that is importable but not registered: refused (os.system would be called
    # with the run's results)
    Case(
        "ssp-unregistered-module-hook",
        ["check", "{tmp}/x.ssp"],
        2,
        r"'os:system'",
        prepare=lambda tmp: (
            write_ssp(tmp, ssd(children='<cosim:Postprocess hook="os:system"/>')) and None
        ),
    ),
    # a scenario TOML is the user's own configuration: its hooks run without the option
    Case(
        "toml-file-hook-runs",
        ["run", "{tmp}/s.toml", "--output-dir", "{tmp}/out", "-q"],
        0,
        prepare=lambda tmp: (evil(tmp), scenario(tmp, 'stop_condition = "evil.py:f"')) and None,
        exists=["{tmp}/ran.marker"],
    ),
]

NAMES = [
    # finding: the study's name became out/sweeps/NAME, outside it with ../
    Case(
        "study-name-parent",
        ["sweep", "{tmp}/study.toml", "--serial", "-q"],
        2,
        r"study\.name.*'\.\./\.\./escaped'.*path separator",
        prepare=lambda tmp: study(tmp, 'name = "../../escaped"') and None,
        absent=["{tmp}/escaped", "{tmp}/out"],
    ),
    Case(
        "study-name-absolute",
        ["sweep", "{tmp}/study.toml", "--serial", "-q"],
        2,
        r"study\.name.*absolute",
        prepare=lambda tmp: study(tmp, f'name = "{tmp}/abs"') and None,
        absent=["{tmp}/abs", "{tmp}/out"],
    ),
    Case(
        "study-name-dotdot",
        ["sweep", "{tmp}/study.toml", "--serial", "-q"],
        2,
        r"study\.name",
        prepare=lambda tmp: study(tmp, 'name = ".."') and None,
        absent=["{tmp}/out"],
    ),
    Case(
        "case-label-separator",
        ["sweep", "{tmp}/study.toml", "--dry-run"],
        2,
        r"cases\[0\].*'a/\.\./b'.*path separator",
        prepare=lambda tmp: (
            study(tmp, cases='[[cases]]\ncase = "a/../b"\n"simulation.stop_time" = 0.01\n') and None
        ),
    ),
    Case(
        "ssp-instance-name-path",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out", "--csv-per-instance"],
        2,
        r"instance name",
        prepare=lambda tmp: write_ssp(tmp, ssd(component="../clock")) and None,
        absent=["{tmp}/out", "{tmp}/clock.csv"],
    ),
    Case(
        "export-name-separator",
        ["export-ssp", "{tmp}/s.toml", "--output", "{tmp}/y.ssp", "--name", "../x"],
        2,
        r"--name.*path separator",
        prepare=lambda tmp: scenario(tmp) and None,
        absent=["{tmp}/y.ssp"],
    ),
]


def _symlink_to_precious(name: str, in_dir: str = ""):
    def prepare(tmp: Path) -> None:
        scenario(tmp)
        (tmp / "precious.txt").write_text("precious\n")
        where = tmp / in_dir if in_dir else tmp
        where.mkdir(exist_ok=True)
        (where / name).symlink_to(tmp / "precious.txt")

    return prepare


def precious_intact(link: str):
    def after(tmp: Path, p) -> None:
        assert (tmp / "precious.txt").read_text() == "precious\n", "the link's target changed"
        assert (tmp / link).is_symlink(), f"{link} was replaced"

    return after


def _device(tmp: Path) -> None:
    if os.geteuid() != 0:
        pytest.skip("a device node needs root (mknod)")
    scenario(tmp)
    os.mknod(tmp / "dev.ssp", 0o600 | stat.S_IFCHR, os.makedev(1, 3))  # as /dev/null


def _socket(tmp: Path) -> None:
    import socket

    scenario(tmp)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.bind(str(tmp / "sock.ssp"))  # the node stays after the socket is closed
    s.close()


def _run_dir_with(kind: str, name: str):
    def prepare(tmp: Path) -> None:
        scenario(tmp)
        (tmp / "out").mkdir()
        if kind == "fifo":
            fifo(tmp / "out", name)

    return prepare


OUTPUTS = [
    # finding: export-ssp replaced a FIFO (as root a device) with its archive
    Case(
        "export-output-fifo",
        ["export-ssp", "{tmp}/s.toml", "--output", "{tmp}/out.ssp"],
        2,
        r"--output .*out\.ssp.*a FIFO.*left as it is",
        prepare=lambda tmp: (scenario(tmp), fifo(tmp, "out.ssp")) and None,
        after=still_fifo("out.ssp"),
    ),
    Case(
        "export-output-device",
        ["export-ssp", "{tmp}/s.toml", "--output", "{tmp}/dev.ssp"],
        2,
        r"a character device",
        prepare=_device,
        after=lambda tmp, p: (
            stat.S_ISCHR(os.lstat(tmp / "dev.ssp").st_mode)
            or pytest.fail("the device node was replaced")
        ),
    ),
    Case(
        "export-output-symlink",
        ["export-ssp", "{tmp}/s.toml", "--output", "{tmp}/link.ssp"],
        2,
        r"a symbolic link",
        prepare=_symlink_to_precious("link.ssp"),
        after=precious_intact("link.ssp"),
    ),
    Case(
        "export-output-socket",
        ["export-ssp", "{tmp}/s.toml", "--output", "{tmp}/sock.ssp"],
        2,
        r"a socket",
        prepare=_socket,
        after=lambda tmp, p: (
            stat.S_ISSOCK(os.lstat(tmp / "sock.ssp").st_mode)
            or pytest.fail("the socket was replaced")
        ),
    ),
    Case(
        "run-output-dir-fifo",
        ["run", "{tmp}/s.toml", "--output-dir", "{tmp}/out"],
        2,
        r"--output-dir",
        prepare=lambda tmp: (scenario(tmp), fifo(tmp, "out")) and None,
        after=still_fifo("out"),
    ),
    # finding: the run wrote its log into a FIFO (blocked) and through a link (its target
    # overwritten)
    Case(
        "run-output-file-fifo",
        ["run", "{tmp}/s.toml", "--output-dir", "{tmp}/out"],
        2,
        r"fmu_messages\.log.*a FIFO",
        prepare=_run_dir_with("fifo", "fmu_messages.log"),
        after=still_fifo("out/fmu_messages.log"),
        timeout=FIFO_TIMEOUT,
        absent=["{tmp}/out/metrics.json"],
    ),
    Case(
        "run-output-file-symlink",
        ["run", "{tmp}/s.toml", "--output-dir", "{tmp}/out"],
        2,
        r"fmu_messages\.log.*a symbolic link",
        prepare=_symlink_to_precious("fmu_messages.log", "out"),
        after=precious_intact("out/fmu_messages.log"),
        absent=["{tmp}/out/metrics.json"],
    ),
    Case(
        "sweep-output-dir-fifo",
        ["sweep", "{tmp}/study.toml", "--serial", "-q", "--output-dir", "{tmp}/out"],
        2,
        r"out",
        prepare=lambda tmp: (study(tmp), fifo(tmp, "out")) and None,
        after=still_fifo("out"),
    ),
    Case(
        "sweep-output-file-symlink",
        ["sweep", "{tmp}/study.toml", "--serial", "-q", "--output-dir", "{tmp}/out"],
        2,
        r"sweep\.csv.*a symbolic link",
        prepare=lambda tmp: (_symlink_to_precious("sweep.csv", "out")(tmp), study(tmp)) and None,
        after=precious_intact("out/sweep.csv"),
    ),
    # finding: the sweep's table replaced a FIFO
    Case(
        "sweep-output-file-fifo",
        ["sweep", "{tmp}/study.toml", "--serial", "-q", "--output-dir", "{tmp}/out"],
        2,
        r"sweep\.csv.*a FIFO",
        prepare=lambda tmp: (
            (study(tmp), (tmp / "out").mkdir(), fifo(tmp / "out", "sweep.csv")) and None
        ),
        after=still_fifo("out/sweep.csv"),
        timeout=FIFO_TIMEOUT,
    ),
]

ARCHIVES = [
    # finding: an FMU of 4 MB that unpacks to 1 GiB was unpacked in full and run (exit 0)
    Case(
        "fmu-bomb",
        ["run", "{tmp}/bomb.fmu", "--output-dir", "{tmp}/out"],
        2,
        r"bomb\.fmu.*unpacks to \d+ bytes from \d+.*at most 100x",
        prepare=bomb,
        absent=["{tmp}/out"],
        after=quickly(15.0),
        timeout=120.0,
    ),
    Case(
        "fmu-bomb-in-ssp",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out"],
        2,
        r"clock\.fmu.*unpacks to",
        prepare=bomb_in_ssp,
        absent=["{tmp}/out"],
        after=quickly(20.0),
        timeout=120.0,
    ),
    # finding: an archive that is not one FMU
    Case(
        "fmu-model-description-twice",
        ["run", "{tmp}/two.fmu", "--output-dir", "{tmp}/out"],
        2,
        r"modelDescription\.xml more than once",
        prepare=lambda tmp: (
            fmu_variant(tmp, "two.fmu", {"modelDescription.xml": model_description()}) and None
        ),
        absent=["{tmp}/out"],
    ),
    Case(
        "fmu-model-description-case",
        ["run", "{tmp}/case.fmu", "--output-dir", "{tmp}/out"],
        2,
        r"'modelDescription\.xml' and 'ModelDescription\.xml' are the same file",
        prepare=lambda tmp: (
            fmu_variant(tmp, "case.fmu", {"ModelDescription.xml": model_description()}) and None
        ),
        absent=["{tmp}/out"],
    ),
    Case(
        "fmu-entries-collide-normalised",
        ["inspect", "{tmp}/dot.fmu"],
        2,
        r"are the same file",
        prepare=lambda tmp: (
            fmu_variant(tmp, "dot.fmu", {"./modelDescription.xml": model_description()}) and None
        ),
    ),
    Case(
        "fmu-entry-outside",
        ["run", "{tmp}/out.fmu", "--output-dir", "{tmp}/out"],
        2,
        r"'\.\./escape\.txt' points outside",
        prepare=lambda tmp: fmu_variant(tmp, "out.fmu", {"../escape.txt": b"x"}) and None,
        absent=["{tmp}/out", "{tmp}/escape.txt"],
    ),
    # finding: fmpy's AttributeError as the message ('NoneType' object has no attribute ...)
    Case(
        "fmu-foreign-model-description",
        ["inspect", "{tmp}/foreign.fmu"],
        2,
        r"modelDescription\.xml is not an FMI model description \(root element <foo> "
        r"without fmiVersion\)",
        prepare=lambda tmp: (
            fmu_variant(
                tmp,
                "foreign.fmu",
                rename={"modelDescription.xml": "resources/original.xml"},
                extra={"modelDescription.xml": b"<foo/>"},
            )
            and None
        ),
    ),
    Case(
        "fmu-nested-one-level",
        ["run", "{tmp}/nested.fmu", "--output-dir", "{tmp}/out"],
        2,
        r"no modelDescription\.xml",
        prepare=lambda tmp: (
            fmu_variant(
                tmp, "nested.fmu", rename={"modelDescription.xml": "model/modelDescription.xml"}
            )
            and None
        ),
        absent=["{tmp}/out"],
    ),
]


def _bare_ssd_with_ssv_fifo(tmp: Path) -> None:
    (tmp / "resources").mkdir()
    (tmp / "resources" / "clock.fmu").write_bytes(FMU["CosimTestClock"].read_bytes())
    binding = (
        "<ssd:ParameterBindings><ssd:ParameterBinding "
        'type="application/x-ssp-parameter-set" source="p.ssv"/></ssd:ParameterBindings>'
    )
    (tmp / "x.ssd").write_text(ssd(bindings=binding))
    fifo(tmp, "p.ssv")


READERS = [
    # finding: the readers opened a FIFO and waited for a writer (for ever)
    Case(
        "ssp-fifo",
        ["run", "{tmp}/x.ssp", "--output-dir", "{tmp}/out"],
        2,
        r"x\.ssp.*a FIFO; allowed: a regular file",
        prepare=lambda tmp: fifo(tmp, "x.ssp") and None,
        timeout=FIFO_TIMEOUT,
        absent=["{tmp}/out"],
        after=still_fifo("x.ssp"),
    ),
    Case(
        "ssd-fifo",
        ["check", "{tmp}/x.ssd"],
        2,
        r"x\.ssd.*a FIFO",
        prepare=lambda tmp: fifo(tmp, "x.ssd") and None,
        timeout=FIFO_TIMEOUT,
    ),
    Case(
        "ssv-fifo",
        ["run", "{tmp}/x.ssd", "--output-dir", "{tmp}/out"],
        2,
        r"p\.ssv.*a FIFO",
        prepare=_bare_ssd_with_ssv_fifo,
        timeout=FIFO_TIMEOUT,
        absent=["{tmp}/out"],
    ),
    Case(
        "csv-input-fifo",
        ["run", "{lag}", "--input", "{tmp}/in.csv", "--output-dir", "{tmp}/out"],
        2,
        r"--input .*in\.csv.*a FIFO",
        prepare=lambda tmp: (fifo(tmp, "in.csv"), None)[1] or {"lag": FMU["CosimTestLag"]},
        timeout=FIFO_TIMEOUT,
        absent=["{tmp}/out"],
    ),
    Case(
        "fmu-fifo",
        ["run", "{tmp}/x.fmu", "--output-dir", "{tmp}/out"],
        2,
        r"x\.fmu",
        prepare=lambda tmp: fifo(tmp, "x.fmu") and None,
        timeout=FIFO_TIMEOUT,
        absent=["{tmp}/out"],
    ),
    Case(
        "fmu-fifo-inspect",
        ["inspect", "{tmp}/x.fmu"],
        2,
        r"x\.fmu",
        prepare=lambda tmp: fifo(tmp, "x.fmu") and None,
        timeout=FIFO_TIMEOUT,
    ),
    Case(
        "fmu-fifo-in-scenario",
        ["run", "{tmp}/s.toml", "--output-dir", "{tmp}/out"],
        2,
        r"fmus\.clock\.path",
        prepare=lambda tmp: (
            (
                fifo(tmp, "x.fmu"),
                (tmp / "s.toml").write_text(SCENARIO.format(extra="", clock=tmp / "x.fmu")),
            )
            and None
        ),
        timeout=FIFO_TIMEOUT,
        absent=["{tmp}/out"],
    ),
]

CASES = HOOKS + NAMES + OUTPUTS + ARCHIVES + READERS


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
@pytest.mark.rule("reader-archive", "datafile-hooks", "datafile-output-file")
def test_case(case: Case, tmp_path: Path):
    check(case, tmp_path)


# --------------------------------------------------------------------------------------
# the rules, one by one (in-process)


def test_allowed_hooks_run_in_a_sweep_worker_too(tmp_path):
    """``--allow-hooks`` reaches the sweep's tasks (a worker loads the SSP again)."""
    from cosim import scenario as sc
    from cosim.sweep.study import load_study
    from cosim.sweep.task import make_task

    ssp_naming(children='<cosim:Postprocess hook="{evil}:hook"/>')(tmp_path)
    path = study(tmp_path, base="x.ssp")
    try:
        sc.allow_data_file_hooks(True)
        s = load_study(path)
        assert make_task(s, s.runs[0])["allow_hooks"] is True
        sc.allow_data_file_hooks(False)
        assert make_task(s, s.runs[0])["allow_hooks"] is False
    finally:
        sc.allow_data_file_hooks(False)


@pytest.mark.parametrize(
    "name, ok",
    [
        ("eps", True),
        ("paper run 2", True),
        ("a.b", True),
        ("..x", True),
        ("../x", False),
        ("a/b", False),
        ("a\\b", False),
        ("/abs", False),
        ("..", False),
        (".", False),
        ("", False),
        (" ", False),
        ("a\0b", False),
    ],
)
@pytest.mark.rule("datafile-path-name")
def test_a_name_that_becomes_a_path_is_one_component(name, ok):
    from cosim.scenario.datafiles import check_path_name
    from cosim.scenario.schema import ScenarioError

    if ok:
        assert check_path_name(name, "study.name") == name
    else:
        with pytest.raises(ScenarioError, match="study.name"):
            check_path_name(name, "study.name")


def test_an_archive_larger_than_the_free_space_is_refused(tmp_path, monkeypatch):
    """Within the ratio, but more than the disk holds: refused from the directory alone."""
    import shutil
    from collections import namedtuple

    from cosim.scenario import datafiles
    from cosim.scenario.schema import ScenarioError

    path = tmp_path / "a.zip"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", b"<x/>")
        z.writestr("data.bin", bytes(10 << 20))  # 10 MiB, within 100 x 1 MiB
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda where: usage(1 << 30, 0, 5 << 20))
    with zipfile.ZipFile(path) as z, pytest.raises(ScenarioError, match="free in"):
        datafiles.check_zip(path, z, "FMU", "modelDescription.xml", tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda where: usage(1 << 30, 0, 1 << 30))
    with zipfile.ZipFile(path) as z:
        assert datafiles.check_zip(path, z, "FMU", "modelDescription.xml", tmp_path) > 10 << 20


def test_an_fmu_out_of_bounds_is_never_unpacked(tmp_path, monkeypatch):
    """The bounds are checked from the zip directory: the unzipper is never called, by the
    validation nor by the run's own unzipping (for callers that skip the validation)."""
    import fmpy

    from cosim import scenario as sc
    from cosim.fmi import files
    from cosim.scenario.schema import ScenarioError

    path = tmp_path / "bomb.fmu"
    path.write_bytes(bomb_bytes())

    def extract(*args, **kwargs):
        raise AssertionError("an FMU out of bounds was unpacked")

    monkeypatch.setattr(fmpy, "extract", extract)
    with pytest.raises(ScenarioError, match=r"unpacks to 10\d{8} bytes from \d+.*at most 100x"):
        sc.read_model(path, "fmus.bomb.path")
    with pytest.raises(ScenarioError, match="at most 100x"):
        files.unzip_fmu(path, workdir=tmp_path)
    assert not list(tmp_path.glob("cosim-fmus-*/*/resources"))


@pytest.mark.rule("reader-regular-file")
def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    """:func:`open_regular` never blocks, also when the FIFO appears after the first check."""
    import threading

    from cosim.scenario import datafiles
    from cosim.scenario.schema import ScenarioError

    path = fifo(tmp_path, "in.csv")
    outcome = {}

    def read():
        try:
            datafiles.open_regular(path, "--input")
        except ScenarioError as e:
            outcome["error"] = str(e)

    t = threading.Thread(target=read, daemon=True)
    t.start()
    t.join(10)
    assert not t.is_alive(), "open_regular blocked on a FIFO"
    assert "a FIFO" in outcome["error"]
    with datafiles.open_regular(REPO / "pyproject.toml", "x") as f:  # a regular file: read
        assert f.read(9) == b"[build-sy"


@pytest.mark.rule("datafile-hooks")
def test_the_project_registers_the_hooks_its_scenarios_name():
    """The hooks `cosim export-ssp` writes for the shipped scenarios are registered (an SSP
    exported from them runs without --allow-hooks)."""
    import tomllib

    from cosim.scenario.datafiles import registered_hooks

    registered = registered_hooks()
    for path in sorted((REPO / "scenarios").glob("*.toml")):
        data = tomllib.loads(path.read_text())
        named = (
            [data["simulation"].get("stop_condition")]
            + data.get("postprocess", {}).get("hooks", [])
            + data.get("postprocess", {}).get("plots", [])
        )
        for hook in filter(None, named):
            assert hook in registered, f"{path.name}: {hook} is not registered in cosim.hooks"
    declared = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["entry-points"][
        "cosim.hooks"
    ]
    assert set(declared.values()) <= set(registered), (
        "the editable install is out of date (run scripts/setup.sh)"
    )
