"""``fcm-mc SCENE.toml [-o FILE] [--overwrite] [--omega Ω] [--realisations R] [--seed S]
[--standard-error SE]``: Monte-Carlo force chains on the scene's lattice.

The scene's ``[monte_carlo]`` table says how to sample (``docs/monte-carlo.md``); the options
replace its keys.  Under ``mpirun`` the realisations are spread over the ranks, with the same
result on any number of ranks.  Every error is one line on standard error.

Exit statuses: 0 a stationary ensemble written; 2 bad usage or input, or a scene fcm-mc
refuses (nothing written); 3 no stationary state (nothing written when the mean grows; the
file kept with ``stationary = false`` when a realisation drifted); 5 the output could not be
written.
"""
from __future__ import annotations

import argparse
import sys

from ..errors import FcmError

USAGE = ("fcm-mc SCENE.toml [-o FILE] [--overwrite] [--omega Ω] [--realisations R] "
         "[--seed S] [--standard-error SE]")
EXIT_STATUSES = {0: "a stationary ensemble: files written",
                 2: "bad usage or input, or a scene fcm-mc refuses: nothing written",
                 3: "no stationary state: nothing written when the mean grows, the file kept "
                    "with stationary = false when a realisation drifted",
                 5: "the output could not be written: nothing left behind"}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fcm-mc", usage=USAGE, formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Simulate the force chains of a scene (Monte-Carlo) and write the "
                    "ensemble's mean, standard errors and force distributions as HDF5.",
        epilog="exit status:\n" + "\n".join(f"  {s}  {m}" for s, m in EXIT_STATUSES.items()))
    p.add_argument("scene", help="scene file (TOML) with a [monte_carlo] table")
    p.add_argument("-o", "--output", help="output HDF5 file (default: the scene's [output] file)")
    p.add_argument("--overwrite", action="store_true", help="replace existing output files")
    p.add_argument("--omega", type=float, help="Ω, chain quanta per unit density")
    p.add_argument("--realisations", type=int, help="realisations (the most, with a target)")
    p.add_argument("--seed", type=int, help="seed of the realisations' streams")
    p.add_argument("--standard-error", type=float, dest="standard_error",
                   help="target relative standard error of σ_zz below the load centre")
    p.add_argument("--version", action="version", version=_version())
    return p


def _version() -> str:
    from ..version import __version__
    return f"fcm-mc {__version__}"


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(sys.argv[1:] if argv is None else list(argv))
    from mpi4py import MPI

    from ..montecarlo.runner import NoStationaryStateError, run
    comm = MPI.COMM_WORLD
    overrides = {"omega": args.omega, "realisations": args.realisations, "seed": args.seed,
                 "standard_error": args.standard_error}
    try:
        result = run(args.scene, args.output, overwrite=args.overwrite, comm=comm,
                     overrides=overrides)
    except (FcmError, NoStationaryStateError) as exc:
        if comm.rank == 0:
            sys.stderr.write(f"fcm-mc: error: {exc}\n")
            sys.stderr.flush()
        return exc.exit_status
    except Exception as exc:  # a bug on one rank must end the job, not hang it
        sys.stderr.write(f"fcm-mc: internal error on rank {comm.rank}: "
                         f"{type(exc).__name__}: {exc}\n")
        sys.stderr.flush()
        if comm.size > 1:
            comm.Abort(1)
        raise
    return result.status


if __name__ == "__main__":
    sys.exit(main())
