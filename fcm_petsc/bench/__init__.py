"""``fcm-bench``: accuracy and cost of fcm-petsc, measured (``python -m fcm_petsc.bench``).

Studies (each writes ``<study>.csv``, ``<study>.md`` and ``<study>.png`` into ``--out``):

* ``accuracy``     observed order of the three schemes: (a) against the exact linearised
                   solution on an x-periodic slab, (b) the σ_zz response of a nonlinear
                   normal-load scene against a Richardson-extrapolated reference;
* ``workprecision`` error against wall time (median of repeats) and against peak memory;
* ``solvers``      the default lattice multigrid against direct and algebraic solvers;
* ``workunits``    residual and Jacobian cost, the solve in residual evaluations;
* ``parallel``     the largest case on 1 and 2 ranks, with PETSc's ``-log_view`` saved;
* ``iterations``   linear iterations per Newton step against spacing and depth;
* ``report``       the targets with their measured values (``targets.md``) from the CSVs.

The measuring code is here; the command line is :mod:`fcm_petsc.bench.cli`.  Nothing in this
package initialises PETSc on import: :func:`main` does.
"""
from __future__ import annotations


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``fcm-bench``: see :mod:`fcm_petsc.bench.cli`."""
    from .cli import main as _main
    return _main(argv)


__all__ = ["main"]
