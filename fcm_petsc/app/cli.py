"""``fcm-run SCENE.toml [-o FILE] [--overwrite] [PETSc options...]``.

The program's own flags are taken out of the argument list; everything else goes to
``petsc4py.init`` (this is the only place PETSc is initialised), so ``-snes_monitor``,
``-ksp_type``, ``-pc_type``, ``-log_view`` and every other PETSc option work.

``--initial-guess FILE`` starts Newton from an earlier output's densities.  ``-help`` (a
PETSc option) lists PETSc's options and fcm-petsc's own (:mod:`fcm_petsc.solve.options`).

Exit statuses: :data:`fcm_petsc.errors.EXIT_STATUSES` (``docs/exit-codes.md``); every error
is one line on standard error.
"""
from __future__ import annotations

import argparse
import sys
from ..errors import EXIT_STATUSES, EXIT_UNPHYSICAL, FcmError, PetscError, SolveError
from ..solve import options

USAGE = "fcm-run SCENE.toml [-o FILE] [--overwrite] [--initial-guess FILE] [PETSc options...]"
OWN_WITH_VALUE = ("-o", "--output", "--initial-guess")
OWN_FLAGS = ("--overwrite", "-h", "--help", "--version")


def split_arguments(argv: list[str]) -> tuple[list[str], list[str]]:
    """fcm-run's own arguments and PETSc's; a ``.toml`` word is the scene, never an option's
    value (:func:`fcm_petsc.solve.options.split_arguments`)."""
    return options.split_arguments(argv, OWN_WITH_VALUE, OWN_FLAGS,
                                   lambda word: word.endswith(".toml"))


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fcm-run", usage=USAGE, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Solve a force chain model scene with PETSc and write HDF5 output. "
                    "Unrecognised options go to PETSc's options database.",
        epilog="PETSc options and fcm-petsc's own -fcm_ options (types, ranges, defaults):\n"
               "  fcm-run SCENE.toml -help    (and docs/options.md)\n\n"
               "exit status:\n" + "\n".join(f"  {status}  {meaning}"
                                            for status, meaning in EXIT_STATUSES.items()))
    p.add_argument("scene", help="scene file (TOML)")
    p.add_argument("-o", "--output", help="output HDF5 file (default: the scene's [output] file)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--initial-guess", metavar="FILE",
                   help="start Newton from the densities of an earlier output (any lattice)")
    p.add_argument("--version", action="version", version=_version())
    return p


def _version() -> str:
    from ..version import __version__
    return f"fcm-run {__version__}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    own, petsc_args = split_arguments(argv)
    args = parser().parse_args(own)     # exits 2 with a usage line on bad usage

    import petsc4py
    petsc4py.init([sys.argv[0]] + petsc_args)
    from petsc4py import PETSc

    from .runner import run

    comm = PETSc.COMM_WORLD
    if PETSc.Options().hasName("help"):
        options.print_help(comm)
    try:
        result = run(args.scene, args.output, overwrite=args.overwrite,
                     initial_guess=args.initial_guess, comm=comm)
    except (FcmError, PETSc.Error) as exc:
        error = exc if isinstance(exc, FcmError) else PetscError.from_petsc(exc)
        if isinstance(error, SolveError):
            warn_unused(error.stats.unused_options)
        solving = isinstance(error, (SolveError, PetscError))
        _error(f"{args.scene}: {error}; no output written" if solving else str(error))
        return error.exit_status
    except Exception as exc:  # a bug on one rank must end the job, not hang it
        sys.stderr.write(f"fcm-run: internal error on rank {comm.getRank()}: "
                         f"{type(exc).__name__}: {exc}\n")
        sys.stderr.flush()
        if comm.getSize() > 1:
            comm.tompi4py().Abort(1)
        raise
    warn_unused(result.stats.unused_options)
    if result.status == EXIT_UNPHYSICAL:
        cause = f"; {result.cause}" if result.cause else ""
        _error(f"{result.diagnostics.message()}{cause}; kept {result.path} with physical = false")
    return result.status


def warn_unused(names: list[str]) -> None:
    """Warn (rank 0) about options that no PETSc object used: a typo must not pass silently."""
    from petsc4py import PETSc
    for name in names:
        PETSc.Sys.Print(f"fcm-run: warning: option -{name} was not used by any PETSc object "
                        "(a typo?)", comm=PETSc.COMM_WORLD)


def _error(message: str) -> None:
    from petsc4py import PETSc
    if PETSc.COMM_WORLD.getRank() == 0:
        sys.stderr.write(f"fcm-run: error: {message}\n")
        sys.stderr.flush()


if __name__ == "__main__":
    sys.exit(main())
