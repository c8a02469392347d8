"""Fault containment in another importer: a plant fault mid-run in libcosim surfaces as an
error carrying the FMU's message, and the host process does not crash.

The plant is pushed out of its workspace by constant forces (Gamma1 = -50 N, Gamma2 = +50 N):
after ~32 ms its step fails; the FMU logs the cause with fmi2Error status and returns
fmi2Error; libcosim stops and logs the FMU's message. The host runs in a subprocess so that a
crash (a signal) fails this test instead of killing the suite; after the fault the same
process tears the execution down, runs a second, healthy system and exits normally.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from cosim.ssp import write as ssp_write

ROOT = Path(__file__).resolve().parents[1]

HOST = r"""
import gc, json, sys
sys.path.insert(0, {root!r})
from cosim.ssp import importers

report = {{}}
try:
    importers.run_libcosim({faulty!r}, ["plant.q1", "plant.fault_code"])
    report["raised"] = False
except importers.ImporterError as e:
    report.update(raised=True, message=str(e), time=e.time,
                  log="\n".join(e.messages))
gc.collect()  # the execution, its FMU instances and the libraries are gone by now
report["teardown"] = True
ok = importers.run_libcosim({healthy!r}, ["plant.q1"])
report["second_run_rows"] = len(ok.time)
print(json.dumps(report))
"""


def _scenario(tmp_path: Path, plant: Path, name: str, inputs: str, stop: float):
    from cosim import scenario

    path = tmp_path / f"{name}.toml"
    path.write_text(f"""
[simulation]
stop_time = {stop}
base_step = 1e-3
algorithm = "jacobi"
[fmus.plant]
path = "{plant.as_posix()}"
inputs = {{ {inputs} }}
[record]
variables = ["plant.q1", "plant.fault_code"]
""")
    s = scenario.load(path)
    scenario.validate(s)
    return s


def test_plant_fault_in_libcosim_is_an_error_not_a_crash(tmp_path, any_plant_fmu):  # noqa: F811
    import cosim

    plant_fmu = any_plant_fmu
    faulty = _scenario(tmp_path, plant_fmu, "faulty", "Gamma1 = -50.0, Gamma2 = 50.0", 1.0)
    healthy = _scenario(tmp_path, plant_fmu, "healthy", "Gamma1 = 0.0, Gamma2 = 0.0", 0.05)
    ours = cosim.run(faulty)
    # our master: fmi2Error -> "error"
    assert ours.status == "error" and "left the rails' stroke" in ours.message
    faulty_ssp = ssp_write.export(faulty, tmp_path / "faulty.ssp")
    healthy_ssp = ssp_write.export(healthy, tmp_path / "healthy.ssp")

    code = HOST.format(root=str(ROOT), faulty=str(faulty_ssp), healthy=str(healthy_ssp))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, (
        f"host exited with {proc.returncode} (negative: killed by signal "
        f"{-proc.returncode})\n{proc.stdout}\n{proc.stderr}"
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["raised"], report
    msg = report["message"]
    # libcosim's own error (fmi2Error: "Model error: <the FMU's last error message>") ...
    assert "Model error" in msg and "plant" in msg, msg
    # ... carrying the FMU's message: cause, time and state
    assert "left the rails' stroke" in msg and "WorkspaceError" in msg and "State: q=(" in msg
    # mid-run, where our master stopped too
    assert 0.0 < report["time"] < 1.0
    assert abs(report["time"] - ours.stop_time) < 1e-9, (report["time"], ours.stop_time)
    # libcosim logged the FMU's message with its FMI status
    assert "[FMI status=error, category=logStatusError]" in report["log"]
    assert report["teardown"] and report["second_run_rows"] == 51
