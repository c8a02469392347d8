"""SSP 1.0 systems: :mod:`.read` turns an ``.ssp`` archive or an ``.ssd`` file into a scenario
(and reads its parameter bindings and default experiment for other importers); :mod:`.write`
writes a scenario as an ``.ssp`` archive (``cosim export-ssp``); :mod:`.importers` runs a
system in OSP libcosim and fmpy, for cross-checks.

This module holds only the names of the format, shared by both; it imports nothing, so that
:mod:`cosim.scenario` can read SSP files through :mod:`.read` without an import cycle.
"""

SSD_NAME = "SystemStructure.ssd"
"""the system structure inside an archive"""

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "cosim": "urn:biglide-cosim:ssp-annotations:1",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
"""The prefixes are part of the format: libcosim's parser (boost property_tree) matches the
qualified names ``ssd:...``, ``ssc:...``, ``ssv:...``, ``osp:...`` literally, and OMSimulator's
(pugixml) ``oms:...``."""

ANNOTATION_TYPE = "org.biglide-cosim"
"""the annotation written by ``cosim export-ssp`` (``cosim:Experiment``, ``cosim:Step``)"""
ANNOTATION_TYPES = (ANNOTATION_TYPE, "org.cosim.master")
"""annotation types read as ours (``org.cosim.master`` with ``cosim:Master``: an older name)"""
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
OMS_ANNOTATION_TYPE = "org.openmodelica"
"""OMSimulator's annotation (``oms:SimulationInformation`` on the root system: its master)"""
FMU_TYPE = "application/x-fmu-sharedlibrary"
FMU_TYPES = (FMU_TYPE, None, "")
"""component types read as FMUs (the attribute is optional)"""
PARAMETER_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")
"""the typed elements of an ``ssv:Parameter``"""


def qualified(tag: str) -> str:
    """``"ssd:System"`` -> ``"{http://ssp-standard.org/...}System"``"""
    prefix, _, local = tag.partition(":")
    return f"{{{NS[prefix]}}}{local}"
