"""The exit statuses of every ``cosim`` command (the interface of the project, docs/master.md)."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["ExitStatus", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "Fail"]


class ExitStatus(IntEnum):
    OK = 0
    """the run (or the command) completed"""
    FAILED = 1
    """the run failed or diverged (partial results kept), or the command could not finish"""
    BAD_INPUT = 2
    """bad input, refused before any stepping: nothing written"""
    SIGINT = 130
    """interrupted by SIGINT (128 + 2): stopped at a communication point, rows kept,
    metrics.json status "interrupted" (cosim.algorithm.signals)"""
    SIGTERM = 143
    """interrupted by SIGTERM (128 + 15), as SIGINT"""


EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = ExitStatus.OK, ExitStatus.FAILED, ExitStatus.BAD_INPUT


class Fail(Exception):
    """A command ends with exit status ``code`` and the one-line ``message`` (the command
    line prints it as ``cosim: error: MESSAGE``)."""

    def __init__(self, code: int, message: str):
        super().__init__(message)
        self.code = code
