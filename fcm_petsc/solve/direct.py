"""A direct solve (MUMPS LU) where the lattice multigrid cannot solve a linear system.

The multigrid is built for absorbing problems: about a stressed packing every chain is lost
at a rate of at least 1 per mean free path.  Around the zero background nothing absorbs
(splitting alone multiplies chains, and the linearisation about P = 0 is splitting alone),
its smoothers amplify what they should damp and FGMRES stops at ``ksp_max_it`` (measured on
20 x 10 at spacing 0.25).  A direct factorisation does not care.  With the default
``-pc_type mg`` the solver therefore uses ``-ksp_type preonly -pc_type lu
-pc_factor_mat_solver_type mumps`` from the start where the background does not absorb
(the discretisation says whether it absorbs), and retries once with it a linear solve the
multigrid failed; ``-fcm_direct_fallback 0`` switches both off.

MUMPS is given the memory this rank may use (ICNTL(23): the node's available memory shared
among its ranks, less a margin) and refuses after its analysis, before allocating the
factors, when its own estimate is larger; the error then says how much it wanted.
"""
from __future__ import annotations

from typing import Callable

from mpi4py import MPI
from petsc4py import PETSc

from ..files import provenance

#: Share of the available memory MUMPS may take (the rest: the Jacobian, vectors, Python).
MEMORY_SHARE = 0.8
#: MUMPS's INFOG(1) when its memory estimate exceeds ICNTL(23).
MUMPS_OUT_OF_MEMORY = -19


def memory_per_rank_mb(comm: PETSc.Comm) -> int:
    """Megabytes each rank of ``comm`` may give MUMPS (0: no limit known)."""
    mpi = comm.tompi4py()
    available = provenance.available_memory_bytes() or 0
    share = mpi.allreduce(MEMORY_SHARE * available / provenance.ranks_on_node(mpi) / 2**20,
                          op=MPI.MIN)
    return max(1, int(share)) if share > 0 else 0


def switch_to_direct(ksp: PETSc.KSP, A: PETSc.Mat, why: str,
                     log: Callable[[str], None], enabled: bool = True) -> bool:
    """Make ``ksp`` (operator ``A``) a MUMPS LU solve with a memory cap, logging ``why``;
    False if not ``enabled`` (``-fcm_direct_fallback 0``) or this PETSc has no MUMPS."""
    if not enabled:
        return False
    if not PETSc.Sys.hasExternalPackage("mumps"):
        log(f"direct solve: {why}, but this PETSc has no MUMPS")
        return False
    pc = ksp.getPC()
    limit = memory_per_rank_mb(ksp.getComm())
    ksp.setOperators(A, A)            # (the factor matrix is made for the operator)
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc.setType(PETSc.PC.Type.LU)
    pc.setFactorSolverType("mumps")
    pc.setFactorSetUpSolverType()
    pc.getFactorMatrix().setMumpsIcntl(23, limit)
    log(f"direct solve: {why}: MUMPS LU instead of the multigrid "
        f"({limit if limit else 'no'} MB limit per rank)")
    return True


def direct_failure(ksp: PETSc.KSP) -> str:
    """Why the MUMPS solve of ``ksp`` failed, for the error message ("" if it did not)."""
    pc = ksp.getPC()
    if pc.getType() != PETSc.PC.Type.LU or ksp.getConvergedReason() > 0:
        return ""
    status = pc.getFactorMatrix().getMumpsInfog(1)
    if status == MUMPS_OUT_OF_MEMORY:
        need = pc.getFactorMatrix().getMumpsInfog(16)
        return (f"the direct solve needs about {need} MB per rank for its factors, more than "
                f"this node has available: use more nodes or a coarser spacing")
    return f"the direct solve failed too (MUMPS INFOG(1) = {status})"
