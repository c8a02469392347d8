"""Scenario files: what to co-simulate, how, and what to record.

A scenario is a TOML file (see ``docs/master.md`` for the full schema)::

    [simulation]
    stop_time = 1.0
    base_step = 1e-3
    algorithm = "gauss-seidel"

    [fmus.a]
    path = "A.fmu"          # relative to the scenario file
    step = 1e-3

    [[connections]]
    from = "a.y"
    to = "b.u"

:func:`load` reads and checks the structure (no FMU is opened); :func:`validate` then checks
every variable name against the FMUs' modelDescription.xml. Both raise :class:`ScenarioError`,
whose message names the field, the value and what is allowed.

The package, one module per job (this module gathers their public names):

* :mod:`.model` -- the data model: :class:`Scenario`, its FMUs, connections and options;
* :mod:`.read` -- reading TOML (or a dict, or an SSP) into a Scenario;
* :mod:`.structure` -- the structural checks, no FMU opened (:func:`check`);
* :mod:`.edits` -- ``--set`` assignments, presets and variants, times, the algorithm;
* :mod:`.hooks` -- importing the hooks a scenario names, and which a data file may name;
* :mod:`.modeldesc` -- the FMUs' model descriptions, read once per file version;
* :mod:`.validate` -- validation against the FMUs (:func:`validate`);
* :mod:`.parametersets` -- SSP parameter files applied to instances, and their precedence;
* :mod:`.schema`, :mod:`.coupling`, :mod:`.limits`, :mod:`.datafiles` -- the vocabulary of a
  scenario file, its ``[coupling]`` table, the readers' limits, what a data file may do;
* :mod:`.checks` -- the checks before any work (time grid, result size, output directory);
* :mod:`.single` -- one FMU on its own; :mod:`.prepare` -- preparing a scenario for a run.
"""

from __future__ import annotations

from .edits import (  # noqa: F401
    apply_option,
    apply_set,
    option_names,
    parse_value,
    set_algorithm,
    set_step,
    set_times,
    set_value,
    variant_rank,
)
from .hooks import (  # noqa: F401
    allow_data_file_hooks,
    check_data_file_hooks,
    data_file_hooks_allowed,
    hook_fields,
    load_hook,
)
from .model import Connection, FmuConfig, OptionSpec, Scenario, is_multiple, split_name  # noqa: F401
from .modeldesc import check_binary, missing_fmus, read_model  # noqa: F401
from .read import from_dict, load, parse_toml, read_toml  # noqa: F401
from .schema import ALGORITHMS, ALL_OUTPUTS, OPTION_SIMULATION_FIELDS, STEP_RTOL, ScenarioError  # noqa: F401
from .structure import check  # noqa: F401
from .validate import use_fmi_version, validate, variables_of  # noqa: F401

__all__ = [
    "ALGORITHMS",
    "ALL_OUTPUTS",
    "STEP_RTOL",
    "OPTION_SIMULATION_FIELDS",
    "ScenarioError",
    "FmuConfig",
    "Connection",
    "OptionSpec",
    "Scenario",
    "is_multiple",
    "split_name",
    "load",
    "read_toml",
    "from_dict",
    "check",
    "parse_value",
    "apply_set",
    "set_value",
    "set_step",
    "option_names",
    "apply_option",
    "variant_rank",
    "set_times",
    "set_algorithm",
    "load_hook",
    "read_model",
    "check_binary",
    "missing_fmus",
    "variables_of",
    "validate",
    "allow_data_file_hooks",
    "data_file_hooks_allowed",
    "check_data_file_hooks",
    "hook_fields",
    "parse_toml",
]
