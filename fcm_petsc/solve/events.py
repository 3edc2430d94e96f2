"""The PETSc log events and stage of fcm-petsc: every name is in this module.

``-log_view`` lists them beside PETSc's own events (``SNESSolve``, ``KSPSolve``, ...), and the
benchmark reads them back from PETSc's log.  They are registered when this module is first
imported, once per process (PETSc keeps one event per name).  Times are inclusive, as PETSc's
are.

Events of a discretised operator (:class:`~fcm_petsc.chains.assembly.Discretisation`), one set for the
operator a Newton solve iterates with (prefix ``FCM``) and one for the rediscretised coarse
levels of the lattice multigrid (prefix ``FCMMG``):

* ``FCMResidual``: the residual (numpy, on the ghosted local array);
* ``FCMJacValues``: the Jacobian's entries (numpy), scattered block by block into the
  matrix's value arrays;
* ``FCMJacInsert``: assembling the matrix.

Events of the lattice multigrid (:class:`~fcm_petsc.chains.multigrid.LatticeMultigrid`):

* ``FCMMGSetUp``: building the hierarchy (coarse lattices, discretisations, transfers);
* ``FCMMGUpdate``: its coarse operators at each Jacobian (rediscretised levels' Jacobians,
  Galerkin products).

Stage ``FCM grid sequencing``: the solves on coarser lattices that start a solve (all of
them, however deep the nesting); the solve itself stays in its caller's stage.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

from petsc4py import PETSc

#: The events of one operator, after its prefix.
OPERATOR_PARTS = ("Residual", "JacValues", "JacInsert")


@dataclass(frozen=True)
class OperatorEvents:
    """The log events of one kind of discretised operator."""
    residual: PETSc.Log.Event
    jacobian_values: PETSc.Log.Event
    jacobian_insert: PETSc.Log.Event

    @classmethod
    def named(cls, prefix: str) -> "OperatorEvents":
        return cls(*(PETSc.Log.Event(prefix + part) for part in OPERATOR_PARTS))


def timed(event: PETSc.Log.Event) -> Callable:
    """Decorate a function: each call is logged as ``event``."""
    def decorate(function: Callable) -> Callable:
        @functools.wraps(function)
        def timed_call(*args, **kwargs):
            with event:
                return function(*args, **kwargs)
        return timed_call
    return decorate


def logged(kind: str) -> Callable:
    """Decorate a method of an object with ``log_events`` (:class:`OperatorEvents`): each
    call is logged as that object's event ``kind`` (``"residual"``, ...)."""
    def decorate(method: Callable) -> Callable:
        @functools.wraps(method)
        def timed(self, *args, **kwargs):
            with getattr(self.log_events, kind):
                return method(self, *args, **kwargs)
        return timed
    return decorate


#: the operator a Newton solve iterates with
SOLVE = OperatorEvents.named("FCM")
#: the rediscretised coarse levels of the lattice multigrid
MG_LEVEL = OperatorEvents.named("FCMMG")
MG_SETUP = PETSc.Log.Event("FCMMGSetUp")
MG_UPDATE = PETSc.Log.Event("FCMMGUpdate")
GRID_SEQUENCING = PETSc.Log.Stage("FCM grid sequencing")
