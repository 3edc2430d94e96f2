"""Solver options: PETSc's, with defaults in code; the argument splitter of the programs.

Solver choices are PETSc options (no prefix: ``-snes_rtol``, ``-ksp_type``, ``-pc_type``).
Each comes from, in increasing precedence, the defaults here (:data:`COMMON_DEFAULTS` and
:data:`NONLINEAR_DEFAULTS` or :data:`LINEAR_DEFAULTS`, and :data:`PARALLEL_DEFAULTS` on more
than one rank), the scene's ``[solver]`` table and the command line.  The grid-sequencing
(coarse) solves read theirs with the prefix :data:`~fcm_petsc.solve.config.COARSE_PREFIX`
(``-fcm_coarse_snes_max_it``, ``-fcm_coarse_ksp_rtol``), each defaulting to the fine solve's
value.

fcm-petsc's own options, prefixed ``fcm_``, are typed and range-checked and resolved once by
the entry point (:mod:`fcm_petsc.solve.config`); ``fcm-run SCENE.toml -help`` lists them, and
``python -m fcm_petsc.solve.options --markdown`` writes ``docs/options.md``.  The tables need
no PETSc; the functions that touch the options database import it when called.
"""
from __future__ import annotations

import ctypes
import difflib
import sys
from contextlib import contextmanager
from typing import TYPE_CHECKING, Callable, Iterator

from ..errors import UsageError
from .config import COARSE_PREFIX, FCM_OPTIONS

if TYPE_CHECKING:
    from petsc4py import PETSc

#: Prefix (after the PC's) of the multigrid smoothers on Galerkin levels (``mg_levels_``
#: on the others, PCMG's own).
GALERKIN_SMOOTHER_PREFIX = "mg_galerkin_"

#: Defaults for every scene.  Linear ones (no merging, or linearised) replace the Newton
#: iteration by one linear solve (``snes_type ksponly``) to a tight tolerance.
COMMON_DEFAULTS = {
    "snes_max_it": "50",
    "snes_atol": "1e-12",
    "ksp_type": "fgmres",
    "ksp_max_it": "200",
    "ksp_gmres_restart": "50",
    "pc_type": "mg",
    # the smoother (every level but those below): 3 Richardson sweeps of SOR (each rank's
    # block symmetric Gauss-Seidel) before and after the coarse correction: no set-up, no
    # factors, no orthogonalisation.  GMRES(3) sweeps take the same Newton steps but
    # orthogonalise every sweep and keep 3 more vectors a level; block-Jacobi ILU(0) takes
    # the same steps but its factors are a second copy of every level's matrix
    "mg_levels_ksp_type": "richardson",
    "mg_levels_ksp_max_it": "3",
    "mg_levels_pc_type": "sor",
    # ... and of the Galerkin levels below a lattice that resolves the mean free path (coarse,
    # so cheap): GMRES(3) sweeps, which keep a deep hierarchy's W-cycle as good as two levels
    f"{GALERKIN_SMOOTHER_PREFIX}ksp_type": "gmres",
    f"{GALERKIN_SMOOTHER_PREFIX}ksp_max_it": "3",
    f"{GALERKIN_SMOOTHER_PREFIX}ksp_gmres_restart": "3",
    f"{GALERKIN_SMOOTHER_PREFIX}pc_type": "bjacobi",
    f"{GALERKIN_SMOOTHER_PREFIX}sub_pc_type": "ilu",
    # the coarsest level's LU by MUMPS (one rank; on several each rank's redundant copy):
    # PETSc's own LU fills the 1,000-2,000-node Galerkin level (33 nonzeros a row) tenfold
    # and, refactored at every Newton step, dominates the solves of small lattices
    "mg_coarse_pc_factor_mat_solver_type": "mumps",
    "mg_coarse_redundant_pc_factor_mat_solver_type": "mumps",
    # a Galerkin product frees what it keeps for a numeric-only redo (the multigrid makes
    # each afresh and copies it into its level's matrix)
    "mat_product_clear": "true",
}
#: Nonlinear ones use Newton with an l2 line search (bt needs ~50 % more steps on the
#: normal-load scenes) and Eisenstat-Walker inexact linear solves, each at least to a relative
#: 1e-2: with PETSc's 0.3 first and 0.9 largest, the rough Newton directions wander on deep and
#: wide domains (depth 200, width 800, spacing 2: 50 steps without converging; capped: 13).
NONLINEAR_DEFAULTS = {"snes_type": "newtonls", "snes_linesearch_type": "l2",
                      "snes_ksp_ew": "true", "snes_ksp_ew_rtol0": "0.01",
                      "snes_ksp_ew_rtolmax": "0.01", "snes_rtol": "1e-10",
                      "snes_stol": "1e-12", "ksp_rtol": "1e-8"}
LINEAR_DEFAULTS = {"snes_type": "ksponly", "ksp_rtol": "1e-12", "ksp_atol": "1e-13"}
#: On more than one rank the multigrid's Galerkin products ``Pᵀ A P`` use PETSc's
#: "nonscalable" algorithm (``A P``, then ``Pᵀ (A P)``): its symbolic and numeric phases
#: together cost less than the all-at-once algorithm's numeric phase alone
#: (docs/measurements/cost.md).  What it keeps for a numeric-only redo, the whole ``A P``,
#: ``-mat_product_clear`` frees.  One rank's (SeqAIJ) products have no such choice.
PARALLEL_DEFAULTS = {"matptap_via": "nonscalable"}

#: A grid-sequencing solve only starts the finer lattice's Newton, so it stops at this relative
#: residual (or at the fine solve's ``-snes_rtol`` where that is looser) instead of the fine
#: solve's 1e-10: the residual its interpolated solution leaves on the finer lattice is far
#: larger (each lattice's Newton starts at 0.2-2.5 on the scenes measured: 1.4 M-unknown
#: normal-load scene 0.44 either way; depth 200 2.51 against 2.52 after a solve to 1e-3, the
#: same 4 fine steps).  At 5e-2 depth 200's fine Newton started rough enough for a fifth step.
COARSE_SNES_RTOL = 1e-2


@contextmanager
def solver_options(scene_options: dict[str, str], linear: bool,
                   parallel: bool = False, defaults: dict[str, str] | None = None,
                   prefix: str = "") -> Iterator[set[str]]:
    """Insert the scene's options, then the defaults, where not already set; remove them after.

    ``defaults``: those of the equations solved (default: the chain equations', the tables
    here, for a ``linear`` problem or not and, on more than one rank (``parallel``),
    :data:`PARALLEL_DEFAULTS`).  ``prefix``: the options prefix of a solve that must not read
    the command line's unprefixed options (both tables are inserted under it).

    Yields the names of the defaults inserted (so that "unused" warnings can leave them out).
    The command line, already in the database, wins over both; nothing leaks into a later
    run in the same process.  fcm-petsc's own options are not PETSc's: they are resolved
    into a :class:`~fcm_petsc.solve.config.SolverConfig`, not inserted.
    """
    db = _database()
    inserted: dict[str, str] = {}
    if defaults is None:
        defaults = dict(COMMON_DEFAULTS, **(LINEAR_DEFAULTS if linear else NONLINEAR_DEFAULTS),
                        **(PARALLEL_DEFAULTS if parallel else {}))
    for source in (scene_options, defaults):
        for name, value in source.items():
            name = prefix + name
            if name not in FCM_OPTIONS and not db.hasName(name):
                db.setValue(name, value)
                inserted[name] = value
    try:
        yield {name for name in inserted if name[len(prefix):] not in scene_options}
    finally:
        for name in inserted:
            db.delValue(name)


@contextmanager
def coarse_options() -> Iterator[None]:
    """Give every solver option ``X`` in the database the default ``fcm_coarse_X`` (where not
    set) for the grid-sequencing solves; remove these after.  ``-fcm_coarse_snes_rtol``
    defaults to :data:`COARSE_SNES_RTOL` instead (or ``-snes_rtol`` where that is looser).

    fcm-petsc's own options are left out: they apply to every solve unprefixed, and so do
    those of :data:`PARALLEL_DEFAULTS` (PETSc's matrices read them unprefixed).  Inside a
    coarse solve this inserts nothing, so the nested ones share the outermost defaults.
    """
    db = _database()
    present = db.getAll()       # (reading them all does not mark them used)
    own = {"snes_rtol": str(max(COARSE_SNES_RTOL, _number(present.get("snes_rtol"))))}
    inserted = []
    for name, value in dict(present, **own).items():
        coarse = COARSE_PREFIX + name
        if not name.startswith("fcm_") and name not in PARALLEL_DEFAULTS \
                and coarse not in present:
            db.setValue(coarse, value)
            inserted.append(coarse)
    try:
        yield
    finally:
        for name in inserted:
            db.delValue(name)


def _number(text: str | None) -> float:
    """``text`` as a number, 0 where it is absent or no number (PETSc refuses it later)."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return 0.0


def options_in_force() -> dict[str, str]:
    """Every option in the database now."""
    return {k: str(v) for k, v in _database().getAll().items()}


def unused_options() -> list[str] | None:
    """Names of options in the database that nothing has queried, or None if unknown.

    petsc4py 3.18 does not wrap ``PetscOptionsUsed``; it is called through ctypes from the
    PETSc library this process has loaded (found in ``/proc/self/maps``).
    """
    used = _petsc_options_used()
    if used is None:
        return None
    flags = {}
    for name in _database().getAll():
        flag = ctypes.c_int(0)
        used(None, name.encode(), ctypes.byref(flag))
        flags[name] = bool(flag.value)
    return sorted(name for name, was_used in flags.items() if not was_used)


def split_arguments(argv: list[str], with_value: tuple[str, ...], flags: tuple[str, ...],
                    own_word: Callable[[str], bool]) -> tuple[list[str], list[str]]:
    """Separate a program's own arguments from PETSc's.

    ``with_value`` options take the next word (or ``--name=value``), ``flags`` stand alone,
    bare words are the program's; any other ``-option`` is PETSc's and takes the next word
    as its value unless that word starts with ``-`` or ``own_word`` claims it (for fcm-run
    a ``.toml`` file, the scene; for fcm-bench a study's name).

    Every word is honoured or refused here, before PETSc sees it
    (:class:`~fcm_petsc.errors.UsageError`, one line naming the fix):

    * ``--name`` that abbreviates one of the program's own long options is that option;
      one close to such an option (``--overwite``) is refused with the near miss;
    * any other ``--name`` is the PETSc option ``-name``: PETSc reads its options with one
      dash or two alike, and the one spelling is what the solve's checks and the output's
      record see;
    * ``-name=value`` is refused: PETSc takes an option's value from the next word, and would
      otherwise keep an option literally named ``name=value`` and run with the default.
    """
    own_long = [o for o in (*with_value, *flags) if o.startswith("--")]
    own, petsc = [], []
    i = 0
    while i < len(argv):
        a = argv[i]
        name = a.split("=", 1)[0]
        if _is_key(a, 2) and name not in with_value and name not in flags:
            a = _long_option(a, name, own_long)
            name = a.split("=", 1)[0]
        if name in with_value:
            n = 1 if "=" in a else 2
            own += [a, *argv[i + 1:i + n]]
            i += n
        elif a in flags:
            own.append(a)
            i += 1
        elif a.startswith("-") and len(a) > 1:
            if _is_key(a, 1) and "=" in a:
                key, value = a.split("=", 1)
                raise UsageError(f"{argv[i]}: PETSc takes an option's value from the next "
                                 f"word: write {key} {value}".rstrip())
            petsc.append(a)
            if i + 1 < len(argv) and not argv[i + 1].startswith("-") \
                    and not own_word(argv[i + 1]):
                petsc.append(argv[i + 1])
                i += 1
            i += 1
        else:
            own.append(a)
            i += 1
    return own, petsc


def _is_key(word: str, dashes: int) -> bool:
    """``word`` is ``-name`` (``dashes`` 1) or ``--name`` (2), the name starting with a
    letter (``-1`` is a number)."""
    return (len(word) > dashes and word[:dashes] == "-" * dashes
            and word[dashes:dashes + 1].isalpha())


def _long_option(word: str, name: str, own_long: list[str]) -> str:
    """A ``--name`` word that is not one of the program's own long options as written: the
    own option it abbreviates (argparse's rule), else the PETSc option ``-name``; refused
    where it is a near miss of an own option."""
    value = word[len(name):]
    matches = [o for o in own_long if o.startswith(name)]
    if len(matches) == 1:
        return matches[0] + value
    if matches:
        raise UsageError(f"{name} is ambiguous: {', '.join(matches)}")
    near = difflib.get_close_matches(name, own_long, n=1, cutoff=0.75)
    if near:
        raise UsageError(f"unknown option {name}: did you mean {near[0]}?")
    return word[1:]


def help_lines() -> list[str]:
    """The ``-help`` listing of :data:`FCM_OPTIONS`, in PETSc's layout (value now : default)."""
    db = _database()
    lines = ["-" * 40, "fcm-petsc options:"]
    for o in FCM_OPTIONS.values():
        now = db.getString(o.name, "") if db.hasName(o.name) else _show(o.default)
        lines.append(f"  -{o.name} <now {now} : default {_show(o.default)}>: {o.help} "
                     f"({o.allowed})")
    lines.append(f"  -{COARSE_PREFIX}<option>: a SNES, KSP or PC option of the grid-sequencing "
                 "solves (e.g. -fcm_coarse_snes_max_it); default: the fine solve's")
    return lines


def print_help(comm: PETSc.Comm | None = None) -> None:
    """Print :func:`help_lines` on rank 0 of ``comm`` (default: PETSc's world)."""
    from petsc4py import PETSc
    for line in help_lines():
        PETSc.Sys.Print(line, comm=comm or PETSc.COMM_WORLD)


def markdown() -> str:
    """``docs/options.md``: precedence, the fcm_ options, the coarse prefix, PETSc defaults."""
    def table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> list[str]:
        return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
                *("| " + " | ".join(row) + " |" for row in rows), ""]

    def defaults(d: dict[str, str]) -> list[str]:
        return table(("option", "value"), [(f"`-{k}`", f"`{v}`") for k, v in d.items()])

    own = [(f"`-{o.name}`", o.kind.__name__, f"`{_show(o.default)}`", o.allowed, o.help)
           for o in FCM_OPTIONS.values()]
    return "\n".join([
        "# Solver options",
        "",
        "<!-- Generated by `python -m fcm_petsc.solve.options --markdown` from fcm_petsc/solve/options.py;",
        "     tests/test_options.py checks that this page matches. -->",
        "",
        "Every solver setting is an option of PETSc's options database: PETSc's own (SNES, KSP,",
        "PC, without a prefix: `-snes_rtol`, `-ksp_type`, `-pc_type`) and fcm-petsc's, whose",
        "names start with `fcm_`. Each takes its value from, in increasing precedence:",
        "",
        "1. the defaults in code (the tables below);",
        "2. the scene's `[solver]` table (option names without the dash; nested tables are",
        "   joined with `_`);",
        "3. the command line of `fcm-run` (or of any program that initialises petsc4py).",
        "",
        "`fcm-run SCENE.toml -help` lists PETSc's options as the solve reads them and, under the",
        "heading \"fcm-petsc options\", the table below with the values given on the command",
        "line, and exits without solving. A value of an `fcm_` option of the wrong type or out of",
        "range is refused with one line naming the option, the value and what is allowed (exit",
        "status 2): from the scene when it is loaded, from the command line before the solve",
        "starts. Before the solve fcm-run also names every PETSc option that no object of the",
        "solve reads, with its near miss, and refuses it with `--strict` ([fcm-run.md](fcm-run.md)).",
        "",
        "## fcm-petsc options",
        "",
        *table(("option", "type", "default", "allowed", "meaning"), own),
        "They apply to every solve of a run, the grid-sequencing ones included.",
        "",
        "## The grid-sequencing solves: prefix `fcm_coarse_`",
        "",
        "With grid sequencing (`-fcm_grid_sequence N`, N > 0) the scene is first solved on the",
        "lattices of spacing 2^N h, ..., 2h, each solution starting the next; N is at least the",
        "option's value, larger while the coarsest lattice has more than",
        "`-fcm_grid_sequence_nodes` nodes and the next spacing is at most",
        "`-fcm_grid_sequence_max_spacing`. The SNES, KSP and",
        f"PC of these coarse solves read their options with the prefix `{COARSE_PREFIX}`:",
        "`-fcm_coarse_snes_max_it 5`, `-fcm_coarse_ksp_rtol 1e-4`, `-fcm_coarse_pc_type lu`,",
        "`-fcm_coarse_mg_levels_ksp_max_it 2`. Each defaults to the fine solve's value of the",
        "unprefixed option (default, scene or command line, as above), so without them every",
        "level is solved alike, except `-fcm_coarse_snes_rtol`: a grid-sequencing solve only",
        f"gives the next lattice its start, so it stops at a relative residual of {COARSE_SNES_RTOL:g}",
        "(or at `-snes_rtol` where that is looser). A scene's `[solver]` table may set them too.",
        "",
        "## PETSc options set by default",
        "",
        "The multigrid's smoothers read `-mg_levels_` options, except on the Galerkin levels",
        "(coarse operators R A P) below a fine lattice that resolves the mean free path, where",
        f"they read `-{GALERKIN_SMOOTHER_PREFIX}` options (docs/numerics.md); the coarsest level",
        "reads `-mg_coarse_`.",
        "",
        "Every scene:",
        "",
        *defaults(COMMON_DEFAULTS),
        "Nonlinear scenes (merging on, not linearised): Newton with Eisenstat-Walker inexact",
        "linear solves, each to at least a relative 1e-2:",
        "",
        *defaults(NONLINEAR_DEFAULTS),
        "Linear scenes (no merging, or linearised): one linear solve:",
        "",
        *defaults(LINEAR_DEFAULTS),
        "Runs on more than one rank: the multigrid's Galerkin products by PETSc's nonscalable",
        "algorithm, A P then Pᵀ (A P) (one rank's have no such choice); `-mat_product_clear`",
        "above frees the A P it would keep:",
        "",
        *defaults(PARALLEL_DEFAULTS),
    ])


def _show(value: int | float) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _database():
    from petsc4py import PETSc
    return PETSc.Options()


def _petsc_options_used():
    try:
        with open("/proc/self/maps") as maps:
            paths = sorted({line.split()[-1] for line in maps if "libpetsc" in line})
        func = ctypes.CDLL(paths[0]).PetscOptionsUsed
    except (OSError, IndexError, AttributeError):
        return None
    func.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_int)]
    func.restype = ctypes.c_int
    return func


if __name__ == "__main__":
    if sys.argv[1:] != ["--markdown"]:
        sys.exit("usage: python -m fcm_petsc.solve.options --markdown")
    sys.stdout.write(markdown())
