"""The FMUs' model descriptions, read once per file version (cached by path, size and time), and
the binaries they ship.

Part of :mod:`cosim.scenario`, which gathers the public names.
"""

from __future__ import annotations

import functools
from pathlib import Path

from .model import Scenario
from .schema import ScenarioError, repeated


def _file_key(path: Path) -> tuple:
    """(path, size, mtime): what the caches of this process key an FMU file by (an FMU
    rebuilt in place has a new mtime)."""
    st = path.stat()
    return (str(path), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _model_description(key: tuple):
    from fmpy import read_model_description

    return read_model_description(key[0], validate=False)


def read_model(path: Path, origin: str):
    """Read an FMU's modelDescription.xml; any problem is a ScenarioError naming the file.

    Parsed once per file version and process (a sweep worker validates every run's
    scenario: the XML parse was a third of a short run); callers must not modify it."""
    import zipfile

    if not path.exists():
        raise ScenarioError(f"{origin}: FMU file not found: {path}")
    if not path.is_file():
        raise ScenarioError(f"{origin}: not a file: {path}")
    try:  # the archive's directory first: one FMU, that unpacks within bounds
        _zip_names(_file_key(path))
    except (OSError, zipfile.BadZipFile) as e:
        raise ScenarioError(
            f"{origin}: cannot read FMU {path} (corrupt or not an FMU): {type(e).__name__}: {e}"
        ) from None
    except ScenarioError as e:  # it names the file: the origin only if it says more
        raise ScenarioError(str(e) if origin == str(path) else f"{origin}: {e}") from None
    root, version = _description_root(_file_key(path))
    if root != "fmiModelDescription" or not version:  # fmpy: an AttributeError on None
        raise ScenarioError(
            f"{origin}: {path}: modelDescription.xml is not an FMI model "
            f"description (root element <{root}>"
            f"{'' if version else ' without fmiVersion'}); allowed: "
            f'<fmiModelDescription fmiVersion="2.0" or "3.0" ...>'
        )
    try:
        md = _model_description(_file_key(path))
    except Exception as e:  # noqa: BLE001 - any failure means a corrupt FMU
        raise ScenarioError(
            f"{origin}: cannot read FMU {path} (corrupt or not an FMU): {type(e).__name__}: {e}"
        ) from None
    if not str(md.fmiVersion).startswith(("2.", "3.")):
        raise ScenarioError(
            f"{origin}: {path} is an FMI {md.fmiVersion} FMU; FMI 2.0 and 3.0 are supported"
        )
    if md.coSimulation is None:
        raise ScenarioError(
            f"{origin}: {path} does not support co-simulation (FMI {md.fmiVersion} CoSimulation)"
        )
    twice = repeated(v.name for v in md.modelVariables)
    if twice:  # a lookup by name would find one of them
        raise ScenarioError(
            f"{origin}: {path} declares the variable(s) {', '.join(twice)} more "
            f"than once; FMI requires unique variable names"
        )
    return md


def check_binary(path: Path, md, origin: str) -> None:
    """The FMU must contain a binary for this platform (its listing read once per unchanged
    file)."""
    import zipfile

    import fmpy

    ident = md.coSimulation.modelIdentifier
    platform = fmpy.platform_tuple if str(md.fmiVersion).startswith("3.") else fmpy.platform
    member = f"binaries/{platform}/{ident}{fmpy.sharedLibraryExtension}"
    try:
        names = _zip_names(_file_key(path))
    except (OSError, zipfile.BadZipFile) as e:
        raise ScenarioError(f"{origin}: cannot read FMU {path}: {e}") from None
    except ScenarioError as e:
        raise ScenarioError(f"{origin}: {e}") from None
    if member not in names:
        plats = sorted(
            {n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2}
        )
        raise ScenarioError(
            f"{origin}: {path} has no binary for this platform ({member}); "
            f"platforms in the FMU: {', '.join(plats) or 'none'}"
        )


@functools.lru_cache(maxsize=64)
def _description_root(key: tuple) -> tuple[str, str | None]:
    """(local name of the root element, its ``fmiVersion``) of an FMU's modelDescription.xml,
    read up to the root's start tag only (no entity in the content is expanded); ``("", None)``
    when it cannot be read that far (the full parse then says why)."""
    import xml.etree.ElementTree as ET
    import zipfile

    from .datafiles import open_regular

    try:
        with (
            open_regular(key[0], "FMU") as f,
            zipfile.ZipFile(f) as z,
            z.open("modelDescription.xml") as xml,
        ):
            for _, elem in ET.iterparse(xml, events=("start",)):
                return elem.tag.rsplit("}", 1)[-1], elem.get("fmiVersion")
    except Exception:  # noqa: BLE001 - a damaged XML: reported by the full parse
        return "fmiModelDescription", "?"
    return "", None


@functools.lru_cache(maxsize=64)
def _zip_names(key: tuple) -> frozenset:
    """The entry names of an FMU, once its directory is checked (one modelDescription.xml, no
    colliding entries, unpacks within the bounds of :func:`cosim.scenario.datafiles.check_zip`);
    ScenarioError otherwise (not cached: checked again next time)."""
    import tempfile
    import zipfile

    from .datafiles import check_zip, open_regular

    with open_regular(key[0], "FMU") as f, zipfile.ZipFile(f) as z:
        check_zip(key[0], z, "FMU", "modelDescription.xml", tempfile.gettempdir(), size=key[1])
        return frozenset(z.namelist())


def missing_fmus(s: Scenario) -> list[Path]:
    return [f.path for f in s.fmus.values() if not f.path.exists()]
