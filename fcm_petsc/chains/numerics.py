"""What the numerics offer a scene: the discretisation schemes and the surface conditions.

The scene module checks ``[numerics] scheme`` and ``[domain] surface`` against these; the
scheme is implemented in :mod:`fcm_petsc.chains.assembly`, the surface rows in
:mod:`fcm_petsc.chains.problem` and the exact solutions' top condition in :mod:`fcm_petsc.verification.exact`.
No PETSc here.
"""
from __future__ import annotations

#: Discretisations of :class:`fcm_petsc.chains.assembly.Discretisation`, the default first:
#: ``positive`` is the trapezoidal rule (``second-order``) wherever h × loss rate <= 2, the
#: mean free path resolved, and raises θ only on the edges where it is not, so that strong
#: loads keep non-negative densities.  ``explicit`` is θ = 0, forward Euler along the
#: characteristic: first order, and the scheme the Monte-Carlo's ensemble mean obeys
#: (:mod:`fcm_petsc.montecarlo`, ``docs/monte-carlo.md``).
SCHEMES = ("positive", "second-order", "first-order", "explicit")
#: Conditions at the surface z = 0, the default first: prescribed stress (``traction``) or
#: prescribed incoming chains 4 and 5 (``inflow``).
SURFACES = ("traction", "inflow")
