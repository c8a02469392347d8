"""The FMI 2.0 side of the master: status codes and the failure they cause (:mod:`.status`),
one FMU instance with its raw entry points (:mod:`.instance`), unzipped FMUs and the process
exit that FMU libraries need (:mod:`.files`), what an FMU offers (:mod:`.fmuinfo`)."""
