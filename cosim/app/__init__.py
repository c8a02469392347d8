"""The application on top of the master library: the ``cosim`` command line (:mod:`.cli`),
its exit statuses (:mod:`.exit_status`), and the commands built on the library (``cosim
sweep``: :mod:`.sweep`; ``cosim export-ssp``: :mod:`.export_ssp`; the project's robot:
:mod:`.robot`, :mod:`.table1`).

Nothing outside this package imports it (tests/test_structure.py): the library does not
know its command line.
"""
