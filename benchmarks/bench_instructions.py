"""Instructions per communication step of the paper's co-simulation, counted by callgrind.

Wall-clock figures on a shared 2-core VM move by 50 % from hour to hour; instruction counts do
not (two runs agree to 0.2 %). This benchmark runs ``scenarios/paper.toml --eps 1e-3`` (0.5 s,
500 steps; PDC and CTC) under ``valgrind --tool=callgrind`` with the instrumentation switched
on only inside the stepping loop: a progress callback (``benchmarks/instructions_hook.py``,
called at the first base step and at the end) calls ``CALLGRIND_START_INSTRUMENTATION`` at the
start and stops at the end,
through a ten-line C library compiled here against ``valgrind/callgrind.h``. So set-up,
imports and unzipping are not counted; the master's loop, the FMI calls and the FMUs are.

Two builds of the same FMUs are compared: the default one (compiled models) and one with
``compile="off"`` (the same source as pure Python), built into a temporary directory.

Needs valgrind with its headers and a C compiler; otherwise the benchmark says so and returns
no figures. ``BIGLIDE_BENCH_FMU_DIRS=dir1:dir2`` adds other FMU directories (for example FMUs
built from an older commit) to the comparison.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MARKER_SOURCE = r"""
#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_stop(void) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS; }
"""
DRIVER = r"""
import sys
from benchmarks.bench_cosim import _scenario
try:
    from cosim import run
except ImportError:  # a checkout from before the public API in cosim/__init__.py
    from cosim.master import run
fmu_dir, controller, duration = sys.argv[1], sys.argv[2], float(sys.argv[3])
s = _scenario(controller, duration, fmu_dir=fmu_dir)
from benchmarks.instructions_hook import hook
r = run(s, progress=hook, progress_every=10 ** 9)
assert r.ok, r.message
"""


def _marker(tmp: Path) -> Path | None:
    from cosim.build.buildenv import c_compiler

    cc = c_compiler()
    if cc is None or shutil.which("valgrind") is None:
        return None
    src = tmp / "cgmark.c"
    src.write_text(MARKER_SOURCE)
    lib = tmp / "libcgmark.so"
    proc = subprocess.run(
        [cc, "-shared", "-fPIC", "-O2", "-o", str(lib), str(src)], capture_output=True, text=True
    )
    return lib if proc.returncode == 0 else None


def count(
    fmu_dir: Path,
    controller: str,
    lib: Path,
    tmp: Path,
    duration: float = 0.5,
    root: Path = ROOT,
) -> float:
    """Instructions per step of the stepping loop (``duration`` s at 1 ms), with the master's
    code of the checkout ``root`` (this one by default) on ``PYTHONPATH``."""
    out = tmp / f"cg.{controller}.{abs(hash(str(fmu_dir)))}"
    # a fixed hash seed: with random ones the count moves by ~3 % between runs (dict probes)
    env = dict(
        os.environ,
        BIGLIDE_CG_MARKER=str(lib),
        BIGLIDE_CG_T_END=repr(duration),
        PYTHONHASHSEED="0",
        PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
    )
    cmd = [
        "valgrind",
        "--tool=callgrind",
        "--instr-atstart=no",
        f"--callgrind-out-file={out}",
        sys.executable,
        "-c",
        DRIVER,
        str(fmu_dir),
        controller,
        repr(duration),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=root)
    if proc.returncode != 0:
        raise RuntimeError(f"callgrind run in {root} failed: {proc.stderr[-2000:]}")
    total = 0
    for f in tmp.glob(out.name + "*"):
        m = re.search(r"^totals:\s+(\d+)", f.read_text(errors="replace"), re.M)
        total += int(m.group(1)) if m else 0
        f.unlink()
    return total / round(duration / 1e-3)


def bench_instructions(quick: bool = False) -> dict:
    import fmus
    from benchmarks.bench_cosim import _scenario

    tmp = Path(tempfile.mkdtemp(prefix="bench_instr_"))
    try:
        lib = _marker(tmp)
        if lib is None:
            return {
                "figures": {},
                "notes": "skipped: needs valgrind, valgrind/callgrind.h and a C compiler",
            }
        s = _scenario("pdc")  # builds the default FMUs if they are out of date
        default_dir = s.fmus["plant"].path.parent
        pure_dir = tmp / "pure"
        fmus.build_all(pure_dir, compile="off")
        dirs = {
            "default build (compiled models)": default_dir,
            "compile=off (pure Python)": pure_dir,
        }
        extras = filter(None, os.environ.get("BIGLIDE_BENCH_FMU_DIRS", "").split(os.pathsep))
        for k, extra in enumerate(extras, 1):
            # named by position and folder name: a record names no path of the machine
            dirs[f"FMUs {k} of $BIGLIDE_BENCH_FMU_DIRS ({Path(extra).name})"] = Path(extra)
        figures = {}
        for controller in ("pdc", "ctc"):
            counts = {name: count(d, controller, lib, tmp) for name, d in dirs.items()}
            base = counts["default build (compiled models)"]
            for name, c in counts.items():
                figures[f"{controller.upper()}: {name}, instructions per 1 ms step"] = (
                    c / 1e3,
                    "k",
                )
                figures[f"{controller.upper()}: {name} / default build"] = (c / base, "")
        return {
            "figures": figures,
            "notes": "callgrind, the stepping loop only (500 steps of 1 ms), deterministic to ~0.2 %.",
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
