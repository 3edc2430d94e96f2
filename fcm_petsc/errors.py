"""What can go wrong in a run, and the exit status ``fcm-run`` reports for it.

Every error a user can cause or meet is an :class:`FcmError`: its class attribute
``exit_status`` is the status ``fcm-run`` exits with, and its message is one line (line
breaks escaped) naming the problem.  :data:`EXIT_STATUSES` is the table of statuses;
``python -m fcm_petsc.errors --markdown`` writes ``docs/exit-codes.md`` from it.

A negative density in a converged solution is a result, not an error: the run writes its
files with ``physical = false`` and exits with :data:`EXIT_UNPHYSICAL`.  So does, with no
file, a load continuation that meets a negative steady state before the full load
(:class:`UnphysicalPathError`).  No PETSc here
(:meth:`PetscError.from_petsc` reads a ``petsc4py.PETSc.Error`` it is given).
"""
from __future__ import annotations

import re
import sys
from typing import Any, ClassVar

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_UNPHYSICAL = 3
EXIT_NOT_CONVERGED = 4
EXIT_OUTPUT = 5
EXIT_PETSC = 6

#: The exit statuses of ``fcm-run``: status -> what it means and what is written.
EXIT_STATUSES: dict[int, str] = {
    EXIT_OK: "converged, every density non-negative: files written",
    EXIT_USAGE: "bad usage or input, or a scene too large for the job: nothing written",
    EXIT_UNPHYSICAL: "unphysical: converged, but a density is negative beyond round-off (files "
                     "written with physical = false), or load continuation met a negative "
                     "steady state before the full load (nothing written)",
    EXIT_NOT_CONVERGED: "not converged: nothing written",
    EXIT_OUTPUT: "the output could not be written: nothing left behind",
    EXIT_PETSC: "PETSc reported an error (its code and message on the error line): "
                "nothing written",
}

_LINE_BREAKS = {ord(c): f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}"
                for c in "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"}


def one_line(text: str) -> str:
    """``text`` with every line-break character escaped."""
    return text.translate(_LINE_BREAKS)


class FcmError(Exception):
    """Base of fcm-petsc's errors: a one-line message and the exit status of ``fcm-run``."""

    exit_status: ClassVar[int]

    def __init__(self, message: str):
        super().__init__(one_line(message))


class UsageError(FcmError):
    """Bad usage or input."""
    exit_status = EXIT_USAGE


class SceneError(UsageError):
    """Bad scene input; the message names the source, table, key, value and the problem."""


class OptionError(UsageError):
    """A bad value of one of fcm-petsc's own ``-fcm_`` options."""


class InitialGuessError(UsageError):
    """The initial-guess file is missing, incomplete or not an fcm-run output."""


class OutputFileError(UsageError):
    """A solver output file given to a reader (``fcm-post``) is missing, unreadable,
    incomplete or not in the expected layout."""


class ResourceError(FcmError):
    """The scene needs more memory than the job's nodes have: refused before anything is
    allocated (status 2, like bad input: the fix is a larger job or a coarser lattice)."""
    exit_status = EXIT_USAGE


class SolveError(FcmError):
    """The nonlinear or linear solver did not converge; ``stats`` is the solve's
    :class:`~fcm_petsc.solve.stats.SolveStats` (PETSc's reasons and the counts), ``path_point``
    the :class:`~fcm_petsc.solve.continuation.PathPoint` its load continuation left (another solve may
    continue that loading path from it), or None."""
    exit_status = EXIT_NOT_CONVERGED

    def __init__(self, message: str, stats: Any, path_point: Any = None):
        super().__init__(message)
        self.stats = stats
        self.path_point = path_point


class UnphysicalPathError(SolveError):
    """Load continuation converged at a fraction of the load to a state with a negative
    density: the loading path leaves the physical states before the full load."""
    exit_status = EXIT_UNPHYSICAL


class OutputError(FcmError):
    """An output file could not be written."""
    exit_status = EXIT_OUTPUT


class OutputExistsError(OutputError):
    """An output file exists and ``--overwrite`` was not given (a usage error)."""
    exit_status = EXIT_USAGE


class PetscError(FcmError):
    """PETSc reported an error; the message gives its code, where and PETSc's own words."""
    exit_status = EXIT_PETSC

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code

    @classmethod
    def from_petsc(cls, error: Exception) -> "PetscError":
        """The error for a ``petsc4py.PETSc.Error``: code, innermost routine, PETSc's text."""
        code = int(getattr(error, "ierr", -1))
        # petsc4py keeps PETSc's error stack as lines in ``_traceback_``: the routines, each
        # "Name() at file:line", then PETSc's words (the generic text, the specific message)
        lines = [str(line).strip() for line in getattr(error, "_traceback_", None) or []]
        frames = [line for line in lines if _FRAME.match(line)]
        text = "; ".join(line for line in lines if line and not _FRAME.match(line))
        where = f" in {frames[-1].split(' at ')[0]}" if frames else ""
        return cls(f"PETSc error {code}{where}: {text or 'no message'}", code)


_FRAME = re.compile(r"\S+\(\) at \S+:\d+$")   # "KSPSetUp() at ./src/.../itfunc.c:406"


def error_classes() -> list[type[FcmError]]:
    """Every error class of this module with an exit status, in the order of this module
    (fcm-mc's own, defined with it, are in docs/monte-carlo.md)."""
    found, todo = [], [FcmError]
    while todo:
        subclasses = todo.pop(0).__subclasses__()
        found += [c for c in subclasses if c.__module__ == __name__]
        todo += subclasses
    return found


def markdown() -> str:
    """``docs/exit-codes.md``: the table of exit statuses and the errors behind each."""
    classes = error_classes()
    rows = []
    for status, meaning in EXIT_STATUSES.items():
        names = ", ".join(f"`{c.__name__}`" for c in classes if c.exit_status == status)
        if status == EXIT_UNPHYSICAL:
            names = f"none for a converged result; {names} for a loading path"
        rows.append(f"| {status} | {meaning} | {names} |")
    return "\n".join([
        "# fcm-run exit statuses",
        "",
        "<!-- Generated by `python -m fcm_petsc.errors --markdown` from fcm_petsc/errors.py;",
        "     tests/test_exit_codes.py checks that this page matches. -->",
        "",
        "Every error ends the run with one line on standard error, `fcm-run: error: ...`,",
        "naming the problem, and the status below; the errors are classes of",
        "`fcm_petsc.errors`, all derived from `FcmError` (`exit_status` is the status).",
        "Any other status (1 with a Python traceback) is a bug.",
        "",
        "| status | meaning | errors |",
        "|---|---|---|",
        *rows,
        "",
    ])


if __name__ == "__main__":
    if sys.argv[1:] != ["--markdown"]:
        sys.exit("usage: python -m fcm_petsc.errors --markdown")
    sys.stdout.write(markdown())
