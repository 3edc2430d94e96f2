"""``fcm-bench [STUDY ...] [--out DIR] [--quick] [options] [PETSc options]``.

Studies: ``accuracy``, ``workprecision``, ``solvers``, ``workunits``, ``iterations``, ``domain``,
``parallel``, ``report`` or ``all`` (every study, then the report; the full sizes take hours,
``--quick`` seconds).  Without a study it prints its help and does nothing.  Run it under
``mpirun -n 2`` to measure on two ranks; ``parallel`` needs at least two ranks and relaunches
itself under ``mpirun -n 2`` when started on one.  This program's own flags are taken out of
the argument list and the rest goes to ``petsc4py.init`` (the only place PETSc is initialised
here): a PETSc option given on the command line applies to *every* run of every study.

``OMP_NUM_THREADS`` defaults to 1 (set before PETSc loads).

Exit status: 0 when every requested study ran (failing solvers are rows of its tables, not
errors) and for ``--help``, 2 for bad usage (no study named among them), 1 for an internal
error.
"""
from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import time
from pathlib import Path

from ..errors import UsageError
from ..files.provenance import git_commit as _git_commit
from ..solve.options import split_arguments as split
from .studies import STUDIES

STUDY_ORDER = STUDIES + ("report",)
CHOICES = STUDY_ORDER + ("all",)
OWN_WITH_VALUE = ("--out", "--repeats", "--time-limit", "--repeat-below", "--schemes",
                  "--solvers", "--max-unknowns")
OWN_FLAGS = ("--quick", "--no-figures", "--verbose", "-h", "--help")
USAGE = ("fcm-bench [STUDY ...] [--out DIR] [--quick] [--repeats N] [--time-limit S] "
         "[--repeat-below S] [--schemes A,B] [--solvers A,B] [--max-unknowns N] "
         "[--no-figures] [--verbose] [PETSc options]")


def split_arguments(argv: list[str]) -> tuple[list[str], list[str]]:
    """This program's arguments and PETSc's; a study name is never a PETSc option's value."""
    return split(argv, OWN_WITH_VALUE, OWN_FLAGS, lambda word: word in CHOICES)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fcm-bench", usage=USAGE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Accuracy and cost of fcm-petsc: each study writes a CSV, a Markdown table "
                    "and a PNG figure into --out. Unrecognised options go to PETSc and apply "
                    "to every run of every study.",
        epilog="examples:\n"
               "  fcm-bench all --quick --out /tmp/bench         # every study at tiny sizes\n"
               "  mpirun -n 2 fcm-bench domain --out bench-out   # the domain rule's study\n\n"
               "docs/measurements/README.md says which study measured which table.")
    p.add_argument("studies", nargs="*", metavar="STUDY",
                   help=f"one or more of {', '.join(CHOICES)}")
    p.add_argument("--out", default="bench-out", help="output folder (default: bench-out)")
    p.add_argument("--quick", action="store_true",
                   help="tiny sizes (seconds), for tests; default: the full sizes (hours)")
    p.add_argument("--repeats", type=int, help="runs per timed point (default: 3, quick 1)")
    p.add_argument("--time-limit", type=float, help="wall-clock limit per run in seconds")
    p.add_argument("--repeat-below", type=float,
                   help="repeat a timed point only while one run takes less than this (s)")
    p.add_argument("--schemes", help="comma-separated schemes (default: all three)")
    p.add_argument("--solvers", help="comma-separated solver names of the solvers study")
    p.add_argument("--max-unknowns", type=int,
                   help="skip every case with more unknowns than this (a shorter run)")
    p.add_argument("--no-figures", action="store_true", help="write no PNG figures")
    p.add_argument("--verbose", action="store_true", help="print every Newton step")
    return p


def _names(text: str | None, allowed: tuple[str, ...], what: str, p) -> tuple[str, ...]:
    if text is None:
        return allowed
    names = tuple(s.strip() for s in text.split(",") if s.strip())
    bad = [s for s in names if s not in allowed]
    if bad or not names:
        p.error(f"--{what}: unknown {', '.join(bad) or '(none given)'}; "
                f"expected some of {', '.join(allowed)}")
    return names


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = parser()
    try:
        own, petsc_args = split_arguments(argv)
    except UsageError as exc:
        p.error(str(exc))               # exits 2
    args = p.parse_args(own)            # exits 2 with a usage line on bad usage
    if not args.studies:                # the full studies take hours: only when named
        p.print_help()
        sys.stderr.write("fcm-bench: name a study, or all\n")
        return 2
    unknown = [s for s in args.studies if s not in CHOICES]
    if unknown:
        p.error(f"unknown study {', '.join(unknown)}; the studies are {', '.join(CHOICES)}")

    # one thread per rank unless told otherwise: SuperLU_dist (and hypre) are built with
    # OpenMP here, and a thread per core on every rank oversubscribes the machine.  Must
    # precede loading PETSc.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import petsc4py
    petsc4py.init([sys.argv[0]] + petsc_args)
    from petsc4py import PETSc
    PETSc.Log.begin()                   # event times for the breakdowns (cheap)

    from . import cases, studies
    from .measure import Printer
    from .report import report
    from .studies.context import Bench

    plan = cases.QUICK if args.quick else cases.FULL
    comm = PETSc.COMM_WORLD
    echo = Printer(comm, args.verbose)
    todo = list(STUDY_ORDER) if "all" in args.studies else \
        [s for s in STUDY_ORDER if s in args.studies]
    out = Path(args.out)
    if comm.getRank() == 0:
        out.mkdir(parents=True, exist_ok=True)
    comm.barrier()
    b = Bench(
        plan=plan, out=out, comm=comm, echo=echo,
        schemes=_names(args.schemes, cases.SCHEMES, "schemes", p),
        solvers=_names(args.solvers, tuple(plan.solvers) if not args.solvers else
                       tuple(cases.SOLVERS), "solvers", p),
        repeats=args.repeats or plan.repeats,
        time_limit=args.time_limit or plan.time_limit,
        repeat_below=args.repeat_below or plan.repeat_below,
        argv=argv, petsc_argv=petsc_args, figures=not args.no_figures,
        max_unknowns=args.max_unknowns)
    echo(f"fcm-bench {plan.name}: studies {', '.join(todo)}; {comm.getSize()} "
         f"rank{'' if comm.getSize() == 1 else 's'}; out "
         f"{out}; load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if petsc_args:
        echo(f"PETSc options from the command line apply to every run: {' '.join(petsc_args)}")
    started = time.time()
    try:
        for study in todo:
            t = time.perf_counter()
            if study == "report":
                if comm.getRank() == 0:
                    report(out)
                    echo(f"report: wrote {out / 'targets.md'} and {out / 'report.md'}")
            else:
                studies.run(study, b)
            echo(f"{study}: done in {time.perf_counter() - t:.1f} s")
            comm.barrier()
    except Exception as exc:  # a bug on one rank must end the job, not hang it
        sys.stderr.write(f"fcm-bench: internal error on rank {comm.getRank()}: "
                         f"{type(exc).__name__}: {exc}\n")
        sys.stderr.flush()
        if comm.getSize() > 1:
            import traceback
            traceback.print_exc()
            comm.tompi4py().Abort(1)
        raise
    if comm.getRank() == 0:
        _record_invocation(out, argv, todo, plan.name, comm.getSize(), started)
    return 0


def _record_invocation(out: Path, argv, todo, plan, ranks, started) -> None:
    """Append one line describing this invocation to ``runs.jsonl`` (provenance)."""
    from petsc4py import PETSc
    from ..version import __version__
    entry = {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(started)),
             "seconds": round(time.time() - started, 1), "argv": argv, "studies": todo,
             "plan": plan, "ranks": ranks, "host": socket.gethostname(),
             "cpus": os.cpu_count(), "load_end": os.getloadavg(),
             "petsc": ".".join(map(str, PETSc.Sys.getVersion())),
             "fcm_petsc": __version__, "git": _git_commit()}
    with open(out / "runs.jsonl", "a") as f:
        f.write(json.dumps(entry) + "\n")


if __name__ == "__main__":
    sys.exit(main())
