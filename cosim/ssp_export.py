"""The former home of SSP writing and of the foreign importers, kept so that the names
documented before the SSP package (``cosim.ssp_export.run_libcosim``, ``run_fmpy``,
``fmpy_parameter_set``, ``export``, ...) keep working. New code imports
:mod:`cosim.ssp.write`, :mod:`cosim.ssp.read` and :mod:`cosim.importers`.
"""

from .importers import (ImporterError, ImporterResult, fmpy_parameter_set, run_fmpy,  # noqa: F401
                        run_isolated, run_libcosim)
from .ssp import ANNOTATION_TYPE, NS, OSP_ANNOTATION_TYPE, SSD_NAME  # noqa: F401
from .ssp.read import Binding, default_experiment, read_parameter_bindings  # noqa: F401
from .ssp.write import ExportError, add_arguments, build_parser, build_ssd, export, main  # noqa: F401
