"""The scenes, size ladders and solver configurations every study uses (no PETSc here).

Two scenes of one physical size (``width`` x ``depth``, one normal Gaussian load of force 1 and
standard deviation 1 λ at the centre):

* ``periodic``: linearised about the isotropic background, x-periodic, traction surface: the
  exact solution of :func:`fcm_petsc.verification.exact.periodic_response` applies;
* ``normal``: the nonlinear problem with open sides and the traction surface (what a user
  solves): its reference is Richardson-extrapolated.

The depth is a whole number of rows of the coarsest lattice (``depth = rows · h0 · √3/2``), so
every lattice of the halving ladder ``h0, h0/2, ...`` ends exactly at the same depth, and the
depths where the response is compared are rows of every lattice (see :mod:`.analysis`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ..chains.geometry import ROW_FACTOR, lattice_shape
from ..chains.numerics import SCHEMES

#: Solver configurations: name -> PETSc options (the scene's ``[solver]`` table).  ``mg`` is
#: the default (FGMRES + the lattice multigrid, Newton with Eisenstat-Walker).
SOLVERS: dict[str, dict[str, str]] = {
    "mg": {},
    "mumps": {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"},
    "gamg": {"pc_type": "gamg"},
    "hypre": {"pc_type": "hypre", "pc_hypre_type": "boomeramg"},
    "hypre-air": {"pc_type": "hypre", "pc_hypre_type": "boomeramg",
                  "pc_hypre_boomeramg_restriction_type": "1"},
    "asm-ilu": {"pc_type": "asm", "sub_pc_type": "ilu"},
    "bjacobi-ilu": {"pc_type": "bjacobi", "sub_pc_type": "ilu"},
    "superlu_dist": {"ksp_type": "preonly", "pc_type": "lu",
                     "pc_factor_mat_solver_type": "superlu_dist"},
}
SOLVER_LABELS = {
    "mg": "lattice multigrid (default)",
    "mumps": "MUMPS LU",
    "superlu_dist": "SuperLU_dist LU",
    "gamg": "GAMG",
    "hypre": "hypre BoomerAMG (classical)",
    "hypre-air": "hypre BoomerAMG, AIR restriction (type 1)",
    "asm-ilu": "ASM (overlap 1) + ILU(0)",
    "bjacobi-ilu": "block Jacobi + ILU(0)",
}
#: Options of the "one linear solve to rtol 1e-8" measurements (true residual: FGMRES
#: preconditions on the right).
LINEAR_RTOL_1E8 = {"ksp_rtol": "1e-8", "ksp_atol": "1e-50"}
#: Newton with a fixed linear tolerance instead of Eisenstat-Walker.
NEWTON_FIXED_RTOL = {"snes_ksp_ew": "false", "ksp_rtol": "1e-8"}
#: The multigrid with V-cycles throughout (the default is a W-cycle below its rediscretised
#: levels).
V_CYCLE = {"fcm_mg_galerkin_cycles": "1"}
#: Modes of the iteration study: name -> (linearised scene?, solver options); a name with
#: ``-v`` is its namesake with the V-cycle.
ITERATION_MODES = {
    "ew": (False, {}),
    "linear-1e-8": (True, LINEAR_RTOL_1E8),
    "newton-1e-8": (False, NEWTON_FIXED_RTOL),
    "ew-v": (False, V_CYCLE),
    "linear-1e-8-v": (True, {**LINEAR_RTOL_1E8, **V_CYCLE}),
}


@dataclass(frozen=True)
class DomainPlan:
    """Sizes of the ``domain`` study (lengths in λ).

    The response σ_zz − σ_zz,bg on the horizontal ``planes`` (|x − x_load| ≤ ``window``) is
    compared with the ``reference`` domain's (width, depth), at ``spacing``, as the width varies
    at the reference depth (``widths``), as the depth varies at the reference width
    (``depths``), and, for the base of a layer (the plane is the bottom row), as the width
    varies at depth = plane (``widths``).  The discretisation error comes from ``spacings``
    (halving, ending with two levels finer than ``spacing``) on ``spacing_domain``.
    """
    planes: tuple[float, ...]
    window: float
    spacing: float
    reference: tuple[float, float]
    widths: tuple[float, ...]
    depths: tuple[float, ...]
    spacing_domain: tuple[float, float]
    spacings: tuple[float, ...]
    tolerances: tuple[float, ...] = (1e-2, 1e-3)


DOMAIN_FULL = DomainPlan(
    planes=(4.0, 8.0, 16.0), window=12.0, spacing=0.5, reference=(256.0, 128.0),
    widths=(24.0, 32.0, 48.0, 64.0, 96.0, 128.0, 192.0),
    depths=(8.0, 12.0, 16.0, 24.0, 32.0, 48.0, 64.0, 96.0),
    spacing_domain=(64.0, 32.0), spacings=(1.0, 0.5, 0.25, 0.125, 0.0625))
DOMAIN_QUICK = DomainPlan(
    planes=(2.0, 4.0), window=4.0, spacing=0.5, reference=(32.0, 16.0),
    widths=(8.0, 16.0), depths=(4.0, 8.0),
    spacing_domain=(16.0, 8.0), spacings=(1.0, 0.5, 0.25, 0.125))


@dataclass(frozen=True)
class Plan:
    """Sizes of one mode (``full`` or ``quick``)."""
    name: str
    width: float
    depth_rows: int                  # depth = depth_rows · h0 · √3/2
    h0: float                        # coarsest spacing of the ladder
    ladder: tuple[float, ...]        # accuracy / work-precision spacings (halving from h0)
    finest: tuple[float, ...]        # extra second-order levels "where time allows"
    response_rows: tuple[int, ...]   # compared depths, in rows of the h0 lattice
    solver_spacings: tuple[float, ...]
    depth_spacing: float             # the depth series of the iteration study
    depths: tuple[float, ...]
    parallel_spacing: float
    repeats: int
    time_limit: float                # seconds per run
    repeat_below: float              # repeat a run only if one took less than this (s)
    domain: DomainPlan = DOMAIN_FULL
    solvers: tuple[str, ...] = tuple(SOLVERS)
    load_width: float = 1.0
    extra: dict = field(default_factory=dict)

    @property
    def depth(self) -> float:
        return self.depth_rows * self.h0 * ROW_FACTOR

    @property
    def response_depths(self) -> tuple[float, ...]:
        return tuple(m * self.h0 * ROW_FACTOR for m in self.response_rows)


FULL = Plan(
    name="full", width=40.0, depth_rows=23, h0=1.0,
    ladder=(1.0, 0.5, 0.25, 0.125, 0.0625), finest=(0.03125,),
    response_rows=(2, 6, 12, 23),
    solver_spacings=(0.25, 0.125, 0.0625, 0.05),
    depth_spacing=0.25, depths=(10.0, 20.0, 40.0, 80.0, 160.0),
    parallel_spacing=0.05, repeats=3, time_limit=900.0, repeat_below=120.0,
)
QUICK = Plan(
    name="quick", width=8.0, depth_rows=16, h0=0.25,
    ladder=(0.25, 0.125, 0.0625), finest=(),
    response_rows=(4, 8, 16),
    solver_spacings=(0.25, 0.125),
    depth_spacing=0.5, depths=(5.0, 10.0),
    parallel_spacing=0.125, repeats=1, time_limit=60.0, repeat_below=5.0,
    domain=DOMAIN_QUICK, solvers=("mg", "mumps", "gamg", "bjacobi-ilu"),
)


def load(plan: Plan, width: float | None = None) -> dict:
    """The normal load at the centre of a domain of ``width`` (default the plan's)."""
    w = plan.width if width is None else width
    return {"x": 0.5 * w, "force": 1.0, "angle": 90.0, "width": plan.load_width}


def scene_dict(kind: str, plan: Plan, spacing: float, scheme: str = "second-order", *,
               width: float | None = None, depth: float | None = None,
               linearize: bool | None = None, solver: dict | None = None) -> dict:
    """Scene table of ``kind`` (``"periodic"`` or ``"normal"``) at ``spacing``."""
    if kind not in ("periodic", "normal"):
        raise ValueError(f"unknown bench scene {kind!r}")
    w = plan.width if width is None else width
    d = plan.depth if depth is None else depth
    periodic = kind == "periodic"
    lin = periodic if linearize is None else linearize
    return {
        "domain": {"width": w, "depth": d, "spacing": spacing,
                   "lateral": "periodic" if periodic else "open", "surface": "traction"},
        "model": {"effects": ["splitting", "merging"], "merge_weight": 1.0,
                  "linearize": lin, "background": "isotropic"},
        "loads": [load(plan, w)],
        "numerics": {"scheme": scheme},
        "solver": dict(solver or {}),
    }


def unknowns(kind: str, plan: Plan, spacing: float, width: float | None = None,
             depth: float | None = None) -> int:
    """Number of unknowns of the scene (6 per lattice node)."""
    nz, nx = lattice_shape(plan.width if width is None else width,
                           plan.depth if depth is None else depth, spacing, kind == "periodic")
    return 6 * nz * nx
