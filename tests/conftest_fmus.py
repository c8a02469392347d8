"""Fixtures and helpers for tests of the project's FMUs: a plugin of tests/conftest.py (tests
name the fixtures; they import the helpers: ``from tests.conftest_fmus import FmuRun``).

* ``project_fmus`` (session): ``{model name: path}`` of every FMU of ``fmus.CATALOGUE`` whose
  script exists, built once per test session into a temporary directory by ``fmus.build_all``
  (memoised per process too, so importing the fixture into several modules builds once).
* ``plant_fmu`` (session): the path of ``BiglidePlant.fmu``.
* :class:`FmuRun`: a thin low-level fmpy ``FMU2Slave`` wrapper that records the log messages
  (with their status), for tests that drive an FMU step by step.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from ctypes import byref
from pathlib import Path

import pytest

_BUILT: dict[str, dict[str, Path]] = {}
#: Every logger handed to fmpy's logger proxy, kept for the life of the process: the proxy
#: (fmpy.logging.addLoggerProxy) forwards EVERY fmpy instance's messages, those with fmpy's
#: default callbacks too, to the logger registered last, so a logger freed with its FmuRun
#: would be called after it is gone (a segfault at the next logged message).
_LOGGERS: list = []
_EXTRACTED: dict[str, str] = {}

STATUS_NAMES = ("ok", "warning", "discard", "error", "fatal", "pending")


def build_project_fmus(output_dir: Path) -> dict[str, Path]:
    """Build the catalogue into ``output_dir`` (memoised per directory in this process)."""
    key = str(output_dir)
    if key not in _BUILT:
        from fmus import build_all

        _BUILT[key] = {p.stem: p for p in build_all(output_dir)}
    return _BUILT[key]


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory) -> dict[str, Path]:
    if _BUILT:
        return next(iter(_BUILT.values()))
    return build_project_fmus(tmp_path_factory.mktemp("project_fmus"))


@pytest.fixture(scope="session")
def plant_fmu(project_fmus) -> Path:
    return project_fmus["BiglidePlant"]


def extracted(fmu: Path) -> str:
    """Unzip an FMU once per process; return the directory."""
    key = str(fmu)
    if key not in _EXTRACTED:
        from fmpy import extract

        _EXTRACTED[key] = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix=f"{Path(fmu).stem}_"))
    return _EXTRACTED[key]


class FmuRun:
    """One instance of an FMU through fmpy's low-level API, with the log recorded.

    ``status`` of the last call is recorded by :meth:`call` (the FMI status as int); fmpy raises
    ``FMICallException`` for statuses above warning, :meth:`call` turns it into the status.
    """

    def __init__(self, fmu: Path, instance_name: str = "plant", logging_on: bool = True):
        from fmpy import calloc, free, read_model_description
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        self.md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.log: list[tuple[str, str, str]] = []  # (status, category, message)

        def logger(env, instance, status, category, message):
            self.log.append(
                (
                    STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status),
                    (category or b"").decode("utf-8", "replace"),
                    (message or b"").decode("utf-8", "replace"),
                )
            )

        self._logger = fmi2CallbackLoggerTYPE(logger)
        _LOGGERS.append(self._logger)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(self._callbacks))
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=extracted(fmu),
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self.t = 0.0
        self.freed = False

    # -- FMI calls -------------------------------------------------------------------------------
    def call(self, name: str, *args) -> int:
        """Call ``self.fmu.<name>(*args)``; return the FMI status (0 ok ... 4 fatal)."""
        from fmpy.fmi1 import FMICallException

        try:
            getattr(self.fmu, name)(*args)
            return 0
        except FMICallException as exc:
            return int(exc.status)

    def initialize(self, start_time: float = 0.0, **params) -> int:
        self.fmu.setupExperiment(startTime=start_time)
        self.fmu.enterInitializationMode()
        if params:
            self.set(**params)
        self.t = start_time
        return self.call("exitInitializationMode")

    def set(self, **values) -> None:
        reals = {k: v for k, v in values.items() if self.types[k] == "Real"}
        ints = {k: v for k, v in values.items() if self.types[k] == "Integer"}
        if reals:
            self.fmu.setReal([self.vr[k] for k in reals], [float(v) for v in reals.values()])
        if ints:
            self.fmu.setInteger([self.vr[k] for k in ints], [int(v) for v in ints.values()])

    def get(self, *names: str) -> list:
        out = []
        for n in names:
            if self.types[n] == "Integer":
                out.append(self.fmu.getInteger([self.vr[n]])[0])
            else:
                out.append(self.fmu.getReal([self.vr[n]])[0])
        return out

    def get_dict(self, *names: str) -> dict:
        return dict(zip(names, self.get(*names)))

    def step(self, h: float) -> int:
        status = self.call("doStep", self.t, h)
        if status <= 1:
            self.t += h
        return status

    def free(self) -> None:
        if not self.freed:
            self.freed = True
            self.fmu.freeInstance()
            self.fmu.freeLibrary()

    def messages(self, status: str | None = None) -> list[str]:
        return [m for s, _, m in self.log if status is None or s == status]

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:
            self.call("terminate")
        finally:
            self.free()


_FRESH: list[str] = []


def fresh_extracted(fmu: Path, tag: str) -> str:
    """Unzip an FMU into a new directory (removed at the end of the session, as the others)."""
    from fmpy import extract

    d = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix=f"{Path(fmu).stem}_{tag}_"))
    _FRESH.append(d)
    return d


def run_isolated(cmd: list[str], env: dict | None = None, **kwargs) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, **kwargs)`` with TMPDIR a new directory, removed afterwards: for a
    subprocess that unzips FMUs into the temporary directory and exits (or crashes, or is
    killed) without removing them."""
    with tempfile.TemporaryDirectory(prefix="test-subprocess-") as tmp:
        return subprocess.run(
            cmd, env={**(os.environ if env is None else env), "TMPDIR": tmp}, **kwargs
        )


def cleanup_extracted() -> None:  # pragma: no cover - best effort
    for d in [*_EXTRACTED.values(), *_FRESH]:
        shutil.rmtree(d, ignore_errors=True)
    _EXTRACTED.clear()
    _FRESH.clear()
