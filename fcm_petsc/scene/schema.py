"""What a scene holds: frozen dataclasses of the tables ``[domain]``, ``[model]``, ``[[loads]]``,
``[numerics]``, ``[solver]`` and ``[output]``, and the choices of their keys.

The physics and its conventions are those of ``docs/model.md`` (lengths in units of the
splitting mean free path λ, forces per unit length in the units of σ, angles in degrees from
the surface).  :mod:`.reading` builds them from checked input, :mod:`.stored` from a scene
stored in an output file; `Scene.to_toml` writes a scene as solved, defaults filled in.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from ..chains.geometry import lattice_shape
from ..chains.numerics import SCHEMES
from ..physics import model as fcm_model
from .text import toml_value

#: Terms of the source ``S(P)`` a scene may switch on, in canonical order.
EFFECTS = ("splitting", "merging")
#: The equations a scene is solved with, the default first: the six-direction chain equations.
EQUATIONS = ("chains", "large-scale")
LATERAL = ("open", "periodic", "wall")
BOTTOMS = ("open", "wall")
#: What enters through the bottom (and open sides): see `Domain`.
BOUNDARIES = ("background", "mean-load")

#: What ``[model] background`` said: "isotropic", "zero", {"family": "A" | "B", "q": q} or 6 floats.
BackgroundSpec = str | dict[str, Any] | list[float]


@dataclass(frozen=True)
class Domain:
    """The rectangle ``0 <= x <= width``, ``0 <= z <= depth`` and its lattice.

    ``width``, ``depth`` and the node ``spacing`` along x are in λ; ``lateral`` is ``"open"``,
    ``"periodic"`` (period = width) or ``"wall"`` (rigid frictionless side walls at x = 0 and
    x = width, which must then be a multiple of the spacing); ``surface`` is the top
    condition, ``"traction"`` or ``"inflow"``; ``bottom`` is ``"open"`` (upward chains enter
    with background values) or ``"wall"`` (a rigid frictionless bottom on the last lattice
    row, at depth (nz-1)·spacing·√3/2);
    ``boundary`` what enters through an open bottom and open sides:
    ``"background"`` (the background's densities) or ``"mean-load"`` (traction surface,
    nonlinear model: those of the uniform state that carries the background's stress plus
    the mean load, total force / `period`, see `fcm_petsc.physics.uniform`).  On a periodic slab the
    field far below the loads is that state (every row carries the load), so there
    "mean-load" is the default when the loads are not zero; with open sides it is a choice
    of supports.
    """

    width: float
    depth: float
    spacing: float
    lateral: str = "open"
    surface: str = "traction"
    bottom: str = "open"
    boundary: str = "background"

    @property
    def period(self) -> float:
        """The width the loads spread over: the lattice period, or the width if open (λ)."""
        return self.shape[1] * self.spacing if self.periodic else self.width

    @property
    def periodic(self) -> bool:
        """True when the sides are periodic in x."""
        return self.lateral == "periodic"

    @property
    def side_walls(self) -> bool:
        """True when the sides are rigid walls."""
        return self.lateral == "wall"

    @property
    def bottom_wall(self) -> bool:
        """True when the bottom is a rigid wall."""
        return self.bottom == "wall"

    @property
    def shape(self) -> tuple[int, int]:
        """Lattice size ``(nz, nx)``: rows in depth, nodes per row (`geometry.lattice_shape`)."""
        return lattice_shape(self.width, self.depth, self.spacing, self.periodic)

    @property
    def unknowns(self) -> int:
        """Number of unknowns, ``6 nx nz`` (six chain densities per node)."""
        nz, nx = self.shape
        return fcm_model.NDIR * nz * nx


@dataclass(frozen=True)
class Model:
    """Which source terms enter and the uniform background state.

    ``effects`` lists the terms in canonical order (``"splitting"`` always, ``"merging"`` optional);
    ``merge_weight`` is φ0 (dimensionless, 0 < φ0 <= 1); ``linearize`` solves for the perturbation
    about the background; ``background`` holds the six background densities P_k (units of σ) and
    ``background_spec`` what the scene said: ``"isotropic"``, ``"zero"``,
    ``{"family": "A" | "B", "q": q}`` or a list of six floats; ``equations`` the equations
    solved, one of `EQUATIONS`.
    """

    effects: tuple[str, ...] = EFFECTS
    merge_weight: float = 1.0
    linearize: bool = False
    background: tuple[float, ...] = (1.0,) * fcm_model.NDIR
    background_spec: BackgroundSpec = "isotropic"
    equations: str = EQUATIONS[0]

    @property
    def merging(self) -> bool:
        """True when the merging term is on."""
        return "merging" in self.effects


@dataclass(frozen=True)
class Load:
    """A surface load: centre ``x`` (λ), ``force`` per unit length (units of σ), ``angle`` in
    degrees from the surface (60..120, 90 normal) and Gaussian standard deviation ``width`` (λ;
    0 puts it on the nearest surface node)."""

    x: float
    force: float
    angle: float
    width: float

    @property
    def direction(self) -> tuple[float, float]:
        """Unit vector of the force, (cos α, sin α) in (x, z) (exact zeros kept exact)."""
        a = math.radians(self.angle)
        return tuple(0.0 if abs(c) < 1e-15 else c for c in (math.cos(a), math.sin(a)))


@dataclass(frozen=True)
class Numerics:
    """The discretisation: ``scheme`` is one of `SCHEMES`."""

    scheme: str = SCHEMES[0]


@dataclass(frozen=True)
class Output:
    """Where the solution goes: an HDF5 ``file`` name, or None for no file."""

    file: str | None = None


# -- [monte_carlo]: read by fcm-mc only (fcm_petsc.montecarlo, docs/monte-carlo.md) ----------

#: ``[monte_carlo] steps`` and ``burn_in``: chosen from the relaxation time of the mean.
AUTO = "auto"
#: Realisations fcm-mc runs when the scene names neither a number nor a target: without a
#: target, and at most with one.
MC_REALISATIONS = 8
MC_MAX_REALISATIONS = 256
#: Depths of the default force-distribution planes, as fractions of the domain's depth.
MC_PLANE_FRACTIONS = (0.25, 0.5, 0.75)


@dataclass(frozen=True)
class MonteCarlo:
    """How ``fcm-mc`` samples the chains of a scene (``docs/monte-carlo.md``).

    ``omega`` Ω: chain quanta per unit density (a node holds about Ω P_k chains k);
    ``realisations``: independent realisations, or with a ``standard_error`` target (the
    relative standard error of σ_zz below the load centre on every plane) at most so many;
    ``seed``: realisation r draws from ``SeedSequence(seed, spawn_key=(r,))``; ``planes``:
    depths (λ) whose nodes' vertical force is histogrammed; ``steps`` recorded steps and
    ``burn_in`` steps per realisation (integers, or `AUTO`: from the relaxation time);
    ``batches``: batch means per realisation (``steps`` a multiple of it).
    """

    omega: float
    realisations: int = MC_REALISATIONS
    standard_error: float | None = None
    seed: int = 0
    planes: tuple[float, ...] = ()
    steps: int | str = AUTO
    burn_in: int | str = AUTO
    batches: int = 10

    def table(self) -> dict[str, Any]:
        """The table as `Scene.to_toml` writes it (no ``standard_error`` when there is none)."""
        items = dataclasses.asdict(self)
        items["planes"] = list(self.planes)
        if self.standard_error is None:
            del items["standard_error"]
        return items


@dataclass(frozen=True)
class Scene:
    """One numerical experiment.

    ``solver`` maps PETSc option names (no leading dash) to value strings (``""`` is a bare flag).
    ``source`` names where the scene was read from; it does not take part in comparisons.
    """

    domain: Domain
    model: Model
    loads: tuple[Load, ...]
    numerics: Numerics
    solver: dict[str, str]
    output: Output
    monte_carlo: MonteCarlo | None = None
    source: str = field(default="<string>", compare=False)

    def to_toml(self) -> str:
        """The scene as solved, every default filled in; `parse_scene` reads it back equal."""
        m = self.model
        sections = [
            ("[domain]", dataclasses.asdict(self.domain)),
            ("[model]", {"equations": m.equations, "effects": list(m.effects),
                         "merge_weight": m.merge_weight, "linearize": m.linearize,
                         "background": m.background_spec}),
            *(("[[loads]]", dataclasses.asdict(load)) for load in self.loads),
            ("[numerics]", dataclasses.asdict(self.numerics)),
            ("[solver]", self.solver),
            ("[output]", {} if self.output.file is None else {"file": self.output.file}),
        ]
        if self.monte_carlo is not None:
            sections.append(("[monte_carlo]", self.monte_carlo.table()))
        lines = [f"# fcm-petsc scene as solved, defaults filled in; read from {toml_value(self.source)}"]
        for title, items in sections:
            lines += ["", title] + [f"{key} = {toml_value(value)}" for key, value in items.items()]
        return "\n".join(lines) + "\n"


