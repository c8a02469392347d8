"""The master's own cost per base step, on FMUs that do almost nothing.

Four instances of the test FMU ``CosimTestLag`` (tests/fmus_src, one exponential per step) in
a chain (3 connections), 3 recorded variables, 20 000 base steps, through
:func:`cosim.run` with Gauss-Seidel and with Jacobi; against the same FMI calls (the
gets, sets and doSteps the master makes per base step) made raw in a bare Python loop. The
difference is what the master adds: the schedule, the transfers' bookkeeping, the status
checks, the NaN checks and the recording.

The FMU is built with pythonfmu's binary into a temporary directory. Interleaved blocks,
medians. Uses only the public API (``scenario.load``, ``cosim.run``), so that the same file
measures another checkout of the master (``PYTHONPATH=<checkout>``).
Register in ``benchmarks/run.py``: ``"master_loop": "benchmarks.bench_master:bench_master_loop"``.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
N_STEPS = 20_000
BASE = 1e-4

_SCENARIO = """
[simulation]
stop_time = {stop!r}
base_step = {base!r}
algorithm = "{algorithm}"
{fmus}
{connections}
[record]
variables = ["a.x", "c.x", "d.x"]
"""


def _write(tmp: Path, fmu: Path, name: str, n_steps: int) -> Path:
    algorithm = name.removesuffix("_1")
    names = "abcd"
    fmus = "\n".join(
        f'[fmus.{n}]\npath = "{fmu.as_posix()}"\n'
        f"parameters = {{ a = 2.0, b = 1.5, x0 = {0.1 * k!r} }}"
        for k, n in enumerate(names)
    )
    fmus += "\n[fmus.a.inputs]\nu = 1.0"
    conns = "\n".join(
        f'[[connections]]\nfrom = "{s}.x"\nto = "{t}.u"' for s, t in zip(names, names[1:])
    )
    path = tmp / f"chain_{name}.toml"
    path.write_text(
        _SCENARIO.format(
            stop=n_steps * BASE, base=BASE, algorithm=algorithm, fmus=fmus, connections=conns
        )
    )
    return path


def _raw_loop(md, unzip_dir: str, n_steps: int) -> float:
    """The master's FMI calls for this chain, made raw: per base step 3 x (get x, set u),
    4 doSteps, 3 gets of the recorded x. Returns seconds per base step."""
    from ctypes import POINTER, c_double, c_int, c_size_t, c_uint, c_void_p

    from fmpy.fmi2 import FMU2Slave

    insts = []
    for name in "abcd":
        f = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        insts.append(f)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    get = insts[0].dll.fmi2GetReal
    put = insts[0].dll.fmi2SetReal
    step = insts[0].dll.fmi2DoStep
    for fn in (get, put):
        fn.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
        fn.restype = c_int
    step.argtypes = [c_void_p, c_double, c_double, c_int]
    step.restype = c_int
    comps = [c_void_p(f.component) for f in insts]
    vx, vu = (c_uint * 1)(vr["x"]), (c_uint * 1)(vr["u"])
    buf = (c_double * 1)()
    t0 = time.perf_counter()
    for n in range(n_steps):
        t = n * BASE
        for k in range(3):
            get(comps[k], vx, 1, buf)
            put(comps[k + 1], vu, 1, buf)
        for c in comps:
            step(c, t, BASE, 1)
        for k in (0, 2, 3):
            get(comps[k], vx, 1, buf)
    wall = time.perf_counter() - t0
    for f in insts:
        f.terminate()
        f.freeInstance()
    return wall / n_steps


def bench_master_loop(quick: bool = False) -> dict:
    from fmpy import extract, read_model_description
    from pythonfmu import FmuBuilder

    import cosim
    from cosim import scenario

    n_steps = 2_000 if quick else N_STEPS
    blocks = 2 if quick else 7
    with tempfile.TemporaryDirectory(prefix="bench-master-") as tmp:
        tmp = Path(tmp)
        fmu = Path(FmuBuilder.build_FMU(ROOT / "tests" / "fmus_src" / "cosimtest_lag.py", dest=tmp))
        md = read_model_description(str(fmu))
        unzip_dir = extract(str(fmu), unzipdir=str(tmp / "raw"))
        systems = {
            alg: (
                scenario.load(_write(tmp, fmu, alg, n_steps)),
                scenario.load(_write(tmp, fmu, alg + "_1", 1)),
            )
            for alg in ("gauss-seidel", "jacobi")
        }
        per_step: dict[str, list[float]] = {"gauss-seidel": [], "jacobi": [], "raw": []}
        for _ in range(blocks):
            for alg, (s, s1) in systems.items():
                t0 = time.perf_counter()
                r = cosim.run(s)
                wall = time.perf_counter() - t0
                if not r.ok:
                    raise RuntimeError(f"{alg}: {r.message}")
                t0 = time.perf_counter()
                cosim.run(s1)  # the same set-up, one step: what the loop does not cost
                wall -= time.perf_counter() - t0
                per_step[alg].append(wall / (n_steps - 1))
            per_step["raw"].append(_raw_loop(md, unzip_dir, n_steps))
    med = {k: statistics.median(v) for k, v in per_step.items()}
    figures = {
        "master loop, Gauss-Seidel, per base step": (med["gauss-seidel"] * 1e6, "us"),
        "master loop, Jacobi, per base step": (med["jacobi"] * 1e6, "us"),
        "the same FMI calls raw in a bare loop, per base step": (med["raw"] * 1e6, "us"),
        "master's own cost, Gauss-Seidel, per base step": (
            (med["gauss-seidel"] - med["raw"]) * 1e6,
            "us",
        ),
    }
    return {
        "figures": figures,
        "notes": f"4 CosimTestLag instances (pythonfmu binary), 3 connections, 3 recorded "
        f"variables, {n_steps} base steps; the master's figures are the stepping "
        f"loop (a run minus a one-step run of the same system); {blocks} "
        f"interleaved blocks, medians.",
    }
