"""SSP archives, CSV inputs and FMUs that are malformed in ways that used to pass: a reference
out of the archive (read from anywhere on the machine), damaged or duplicated entries, a
component or parameter given twice (the last won), a CSV column given twice (a traceback).
Each is refused with exit status 2 before any work, naming what is wrong."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from tests.test_cli import SCENARIO, cosim

SSD = "SystemStructure.ssd"


@pytest.fixture()
def ssp(write_scenario, tmp_path) -> Path:
    out = tmp_path / "system.ssp"
    p = cosim("export-ssp", write_scenario(SCENARIO), "--output", out, "-q")
    assert p.returncode == 0, p.stderr
    return out


def mutate(src: Path, dst: Path, edit=lambda ssd: ssd, extra: dict | None = None) -> Path:
    """A copy of the archive ``src`` with its SSD edited and entries added."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w") as zo:
        for i in zi.infolist():
            data = zi.read(i)
            if i.filename == SSD:
                data = edit(data.decode()).encode()
            zo.writestr(i.filename, data)
        for name, data in (extra or {}).items():
            zo.writestr(name, data)
    return dst


def source_of(ssp: Path, component: str) -> str:
    import re

    text = zipfile.ZipFile(ssp).read(SSD).decode()
    return re.search(rf'<ssd:Component name="{component}"[^>]*source="([^"]+)"', text).group(1)


def refused(p, out: Path, *fragments):
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    for f in fragments:
        assert f in p.stderr, p.stderr
    assert not out.exists()


@pytest.mark.parametrize("where", ["absolute", "parent", "uri"])
@pytest.mark.rule("master-ssp-refused")
def test_a_component_source_outside_the_archive_is_refused(ssp, tmp_path, where):
    outside = tmp_path / "outside.fmu"
    inside = source_of(ssp, "lag")
    outside.write_bytes(zipfile.ZipFile(ssp).read(inside))  # a real FMU, outside
    ref = {
        "absolute": str(outside),
        "parent": "../" * 12 + str(outside).lstrip("/"),
        "uri": outside.as_uri(),
    }[where]
    bad = mutate(
        ssp, tmp_path / "bad.ssp", lambda t: t.replace(f'source="{inside}"', f'source="{ref}"')
    )
    out = tmp_path / "out"
    refused(cosim("run", bad, "--output-dir", out), out, "points outside the archive", repr(ref))


@pytest.mark.rule("master-ssp-refused")
def test_a_parameter_file_outside_the_archive_is_refused(ssp, tmp_path):
    text = zipfile.ZipFile(ssp).read(SSD).decode()
    import re

    ssv = re.search(r'<ssd:ParameterBinding [^>]*source="([^"]+)"', text).group(1)
    (tmp_path / "outside.ssv").write_bytes(zipfile.ZipFile(ssp).read(ssv))
    bad = mutate(
        ssp,
        tmp_path / "bad.ssp",
        lambda t: t.replace(f'source="{ssv}"', f'source="{tmp_path / "outside.ssv"}"'),
    )
    out = tmp_path / "out"
    refused(cosim("run", bad, "--output-dir", out), out, "points outside the archive")


@pytest.mark.rule("master-ssp-refused")
def test_a_component_declared_twice_is_refused(ssp, tmp_path):
    def twice(t: str) -> str:
        start = t.index('<ssd:Component name="clock"')
        end = t.index("</ssd:Component>", start) + len("</ssd:Component>")
        return t[:end] + t[start:end] + t[end:]

    bad = mutate(ssp, tmp_path / "bad.ssp", twice)
    out = tmp_path / "out"
    refused(cosim("run", bad, "--output-dir", out), out, "component 'clock'", "declared already")


@pytest.mark.rule("reader-archive")
def test_damaged_and_duplicated_archive_entries_are_refused(ssp, tmp_path):
    out = tmp_path / "out"
    dup = mutate(ssp, tmp_path / "dup.ssp", extra={SSD: zipfile.ZipFile(ssp).read(SSD)})
    refused(cosim("run", dup, "--output-dir", out), out, f"holds {SSD} more than once")
    # a deflated entry whose stream is damaged (the zip's directory intact)
    damaged = tmp_path / "damaged.ssp"
    with zipfile.ZipFile(ssp) as zi, zipfile.ZipFile(damaged, "w", zipfile.ZIP_DEFLATED) as zo:
        for i in zi.infolist():
            zo.writestr(i.filename, zi.read(i))
    data = bytearray(damaged.read_bytes())
    info = zipfile.ZipFile(damaged).getinfo(SSD)
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)
    for k in range(start + 10, start + min(info.compress_size, 200)):
        data[k] ^= 0x5A
    damaged.write_bytes(bytes(data))
    refused(cosim("run", damaged, "--output-dir", out), out, "damaged SSP archive")


def test_an_archive_that_unpacks_to_far_more_than_its_size_is_refused(ssp, tmp_path, monkeypatch):
    from cosim.scenario import datafiles
    from cosim.scenario.schema import ScenarioError
    from cosim.ssp import read

    bomb = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(ssp) as zi, zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as zo:
        for i in zi.infolist():
            zo.writestr(i.filename, zi.read(i))
        zo.writestr("resources/zeros.bin", bytes(8 << 20))  # 8 MiB of zeros: about 8 kB
    monkeypatch.setattr(datafiles, "MAX_EXPANSION", 2)  # 2 x max(size, 1 MiB) = 2 MiB here
    with pytest.raises(ScenarioError, match="unpacks to .* allowed: at most 2x"):
        read.read_system(bomb)


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (
            lambda v: v.replace(
                "<ssv:Parameters>",
                '<ssv:Parameters><ssv:Parameter name="a"><ssv:Real value="1.0"/></ssv:Parameter>',
                1,
            ),
            "given twice",
        ),
        (lambda v: v.replace('<ssv:Real value="3.0" />', "<ssv:Real/>", 1), "without a value"),
    ],
)
@pytest.mark.rule("master-ssp-refused")
def test_parameter_values_dropped_or_shadowed_are_refused(ssp, tmp_path, edit, fragment):
    text = zipfile.ZipFile(ssp).read(SSD).decode()
    import re

    m = re.search(r'<ssd:ParameterBinding [^>]*source="([^"]+)"', text)
    ssv = zipfile.ZipFile(ssp).read(m.group(1)).decode()
    assert 'name="a"' in ssv and '<ssv:Real value="3.0" />' in ssv, ssv
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as zi, zipfile.ZipFile(bad, "w") as zo:
        for i in zi.infolist():
            data = zi.read(i)
            zo.writestr(
                i.filename, edit(data.decode()).encode() if i.filename == m.group(1) else data
            )
    out = tmp_path / "out"
    refused(cosim("run", bad, "--output-dir", out), out, "parameter a", fragment)


@pytest.mark.rule("master-csv-input")
def test_csv_input_columns_and_cells(write_scenario, tmp_path, test_fmus):
    fmu = test_fmus["CosimTestLag"]
    out = tmp_path / "out"
    cases = {
        "dup.csv": ("time,u,u\n0,0,1\n0.01,1,2\n", "column 'u' given twice"),
        "cell.csv": ("time,u\n0,0\n0.01,x\n", "line 3, u: 'x' is not a number"),
    }
    for name, (text, fragment) in cases.items():
        (tmp_path / name).write_text(text)
        refused(cosim("run", fmu, "--input", tmp_path / name, "--output-dir", out), out, fragment)
    (tmp_path / "bom.csv").write_bytes(b"\xef\xbb\xbftime,u\n0,0\n0.01,1\n")  # a spreadsheet's
    p = cosim("run", fmu, "--input", tmp_path / "bom.csv", "--output-dir", out, "-d", "0.01")
    assert p.returncode == 0, p.stderr


def test_an_fmu_declaring_a_variable_twice_is_refused(write_scenario, tmp_path, test_fmus):
    src = test_fmus["CosimTestLag"]
    bad = tmp_path / "CosimTestLag.fmu"
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(bad, "w") as zo:
        for i in zi.infolist():
            data = zi.read(i)
            if i.filename == "modelDescription.xml":
                data = data.decode().replace('name="x"', 'name="u"', 1).encode()
            zo.writestr(i, data)
    out = tmp_path / "out"
    p = cosim(
        "run",
        write_scenario(SCENARIO.replace("{CosimTestLag}", bad.as_posix()).replace('"lag.x", ', "")),
        "--output-dir",
        out,
    )
    refused(p, out, "declares the variable(s) u more than once")


def test_export_ssp_checks_its_output_before_writing(write_scenario, tmp_path):
    (tmp_path / "dir.ssp").mkdir()
    p = cosim("export-ssp", write_scenario(SCENARIO), "--output", tmp_path / "dir.ssp")
    assert p.returncode == 2 and "a directory" in p.stderr, p.stderr
    assert list((tmp_path / "dir.ssp").iterdir()) == []


def test_csv_inputs_start_interpolated_at_the_start_time(tmp_path, project_fmus):  # noqa: F811
    """The initial outputs used to come from the file's first row even when the run starts
    between rows (5 N here, not 10 N): the row at t = 0 of an output with direct feedthrough
    showed it."""
    from cosim.observer.results import read_csv

    (tmp_path / "in.csv").write_text("time,Gamma1,Gamma2\n-1,5,-5\n1,15,-15\n")
    out = tmp_path / "out"
    p = cosim(
        "run",
        project_fmus["BiglidePlant"],
        "--input",
        tmp_path / "in.csv",
        "--output-dir",
        out,
        "-d",
        "0.01",
    )
    assert p.returncode == 0, p.stderr
    cols = read_csv(out / "results.csv")
    applied = next(v for k, v in cols.items() if k.endswith("Gamma1_applied"))
    assert cols["time"][0] == 0.0 and applied[0] == 10.0, applied[:3]
