"""``fcm-run SCENE.toml [-o FILE] [--overwrite] [--initial-guess FILE] [--strict] [PETSc options...]``.

The program's own flags are taken out of the argument list; everything else goes to
``petsc4py.init`` (this is the only place PETSc is initialised), so ``-snes_monitor``,
``-ksp_type``, ``-pc_type``, ``-log_view`` and every other PETSc option work.

Every option is honoured or refused before the solve starts:

* ``--name`` is PETSc's ``-name`` unless it is (or abbreviates) one of fcm-run's own flags; a
  near miss of one (``--overwite``) and ``-name=value`` are refused with the fix (exit 2);
* the scene and the ``-fcm_`` options are checked (exit 2 with the key, value and range);
* the solve's PETSc objects are built on a throwaway lattice with the same options
  (:mod:`.preflight`), and every option none of them reads is named on standard error, with
  the near miss where there is one; ``--strict`` makes that an error (exit 2), for
  campaigns;
* ``-help`` prints PETSc's options as this scene's solve reads them and fcm-petsc's own,
  and exits 0 without solving (``fcm-run -help`` without a scene: those of the README's
  scene).

``--initial-guess FILE`` starts Newton from an earlier output's densities.

Exit statuses: :data:`fcm_petsc.errors.EXIT_STATUSES` (``docs/exit-codes.md``); every error
is one line on standard error.
"""
from __future__ import annotations

import argparse
import os
import sys

from ..errors import (EXIT_OK, EXIT_STATUSES, EXIT_UNPHYSICAL, EXIT_USAGE, FcmError,
                      PetscError, SolveError, UsageError)
from ..solve import options

USAGE = ("fcm-run SCENE.toml [-o FILE] [--overwrite] [--initial-guess FILE] [--strict] "
         "[PETSc options...]")
OWN_WITH_VALUE = ("-o", "--output", "--initial-guess")
OWN_FLAGS = ("--overwrite", "--strict", "-h", "--help", "--version")
#: The scene ``fcm-run -help`` (no scene named) lists the options of: the README's.
HELP_SCENE = {"domain": {"width": 60.0, "depth": 30.0, "spacing": 0.25},
              "model": {"effects": ["splitting", "merging"]},
              "loads": [{"x": 30.0, "force": 1.0, "angle": 90.0, "width": 1.0}]}


def split_arguments(argv: list[str]) -> tuple[list[str], list[str]]:
    """fcm-run's own arguments and PETSc's; a ``.toml`` word is the scene, never an option's
    value (:func:`fcm_petsc.solve.options.split_arguments`, which refuses ``-name=value`` and
    near misses of fcm-run's flags)."""
    return options.split_arguments(argv, OWN_WITH_VALUE, OWN_FLAGS,
                                   lambda word: word.endswith(".toml"))


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:      # one line, on the first rank only
        if _first_rank():
            sys.stderr.write(f"{self.prog}: error: {message} (usage: {USAGE})\n")
        self.exit(EXIT_USAGE)


def parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="fcm-run", usage=USAGE, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Solve a force chain model scene with PETSc and write HDF5 output "
                    "(and an XDMF sidecar for ParaView, a JSON summary). Options that are "
                    "not fcm-run's own go to PETSc's options database; every one is checked "
                    "before the solve starts.",
        epilog="example:\n"
               "  mpirun -n 2 fcm-run jobs/scenes/normal.toml -o runs/normal.h5 -snes_monitor\n\n"
               "PETSc options and fcm-petsc's own -fcm_ options (types, ranges, defaults):\n"
               "  fcm-run SCENE.toml -help    (and docs/options.md)\n\n"
               "exit status:\n" + "\n".join(f"  {status}  {meaning}"
                                            for status, meaning in EXIT_STATUSES.items()))
    p.add_argument("scene", nargs="?", help="scene file (TOML; docs/scenes.md)")
    p.add_argument("-o", "--output",
                   help="output HDF5 file (default: the scene's [output] file, relative to "
                        "the working directory; else SCENE's name with .h5 there)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--initial-guess", metavar="FILE",
                   help="start Newton from the densities of an earlier output (any lattice)")
    p.add_argument("--strict", action="store_true",
                   help="refuse (exit 2) options that no PETSc object of the solve reads, "
                        "instead of warning")
    p.add_argument("--version", action="version", version=_version())
    return p


def _version() -> str:
    from ..version import __version__
    return f"fcm-run {__version__}"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        own, petsc_args = split_arguments(argv)
    except UsageError as exc:
        if _first_rank():
            sys.stderr.write(f"fcm-run: error: {exc}\n")
        return exc.exit_status
    p = parser()
    args = p.parse_args(own)     # exits 2 with one line on bad usage

    import petsc4py
    petsc4py.init([sys.argv[0]] + petsc_args)
    from petsc4py import PETSc

    comm = PETSc.COMM_WORLD
    wants_help = PETSc.Options().hasName("help")
    if args.scene is None:
        if not wants_help:
            p.error("the following argument is required: SCENE")
        _print(p.format_help() + "\nPETSc's options of the README's scene (fcm-run "
               "SCENE.toml -help lists a scene's own):")
    checked = _Checked()
    try:
        if wants_help:
            return _help(args.scene, comm)
        _check_options(args, comm, checked)
        from .runner import run
        result = run(checked.scene, args.output, overwrite=args.overwrite,
                     initial_guess=args.initial_guess, comm=comm)
    except (FcmError, PETSc.Error) as exc:
        error = exc if isinstance(exc, FcmError) else PetscError.from_petsc(exc)
        if isinstance(error, SolveError):
            warn_unused(error.stats.unused_options, checked.reported)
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
    warn_unused(result.stats.unused_options, checked.reported)
    if result.status == EXIT_UNPHYSICAL:
        cause = f"; {result.cause}" if result.cause else ""
        _error(f"{result.diagnostics.message()}{cause}; kept {result.path} with physical = false")
    return result.status


class _Checked:
    """The scene and the options reported before the solve (so that the report after it
    names only what the check could not see)."""
    def __init__(self) -> None:
        self.scene = None
        self.reported: set[str] = set()


def _check_options(args: argparse.Namespace, comm, checked: _Checked) -> None:
    """The scene loaded and every option checked before anything large is allocated: the
    scene and the fcm options, the output and the memory, then the PETSc options
    (:func:`.preflight.check_options`): unused ones warned about, or refused with
    ``--strict``."""
    from ..files.output import check_writable
    from ..scene import load_scene
    from ..solve.config import SolverConfig
    from .preflight import check_options
    from .runner import check_memory, output_path

    scene = checked.scene = load_scene(args.scene)
    config = SolverConfig.resolve(scene.solver)
    check_writable(output_path(scene, args.output), args.overwrite)
    check_memory(scene, comm)
    report = check_options(scene, config, comm,
                           grid_sequencing=args.initial_guess is None and config.grid_sequence > 0)
    checked.reported = set(report.unused)
    if report.unused and args.strict:
        raise UsageError("options no PETSc object of the solve reads (--strict): "
                         + "; ".join(report.messages()))
    for message in report.messages():
        _warning(message)


def _help(scene_file: str | None, comm) -> int:
    """``-help``: PETSc's options as the solve of ``scene_file`` (or the README's scene)
    reads them, then fcm-petsc's own; nothing solved, nothing written."""
    from ..scene import load_scene, scene_from_dict
    from ..solve.config import SolverConfig
    from .preflight import check_options

    scene = load_scene(scene_file) if scene_file else scene_from_dict(HELP_SCENE)
    config = SolverConfig.resolve(scene.solver)
    report = check_options(scene, config, comm, grid_sequencing=config.grid_sequence > 0,
                           listing=True)
    _print(report.listing.rstrip("\n"))
    options.print_help(comm)
    return EXIT_OK


def warn_unused(names: list[str], reported: set[str] = frozenset()) -> None:
    """Warn (rank 0, standard error) about options that no PETSc object of the solve used
    and that the check before it did not name already: a typo must not pass silently."""
    for name in names:
        if name not in reported:
            _warning(f"-{name} was read by no PETSc object of the solve")


def _print(text: str) -> None:
    from petsc4py import PETSc
    PETSc.Sys.Print(text, comm=PETSc.COMM_WORLD)


def _warning(message: str) -> None:
    from petsc4py import PETSc
    if PETSc.COMM_WORLD.getRank() == 0:
        sys.stderr.write(f"fcm-run: warning: {message}\n")
        sys.stderr.flush()


def _error(message: str) -> None:
    from petsc4py import PETSc
    if PETSc.COMM_WORLD.getRank() == 0:
        sys.stderr.write(f"fcm-run: error: {message}\n")
        sys.stderr.flush()


def _first_rank() -> bool:
    """Whether this process is the first rank of its MPI job, before MPI is initialised (the
    launchers' environment; true outside a launcher)."""
    for name in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK", "SLURM_PROCID"):
        if name in os.environ:
            return os.environ[name] == "0"
    return True


if __name__ == "__main__":
    sys.exit(main())
