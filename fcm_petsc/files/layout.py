"""The layout of fcm-run's output files, for the writer and for every reader.

A run writes ``NAME.h5`` and two sidecars next to it: ``NAME.xmf`` (XDMF 2 describing the
fields, for ParaView or VisIt) and ``NAME.json`` (the solve's statistics).  The HDF5 file holds
the fields as datasets indexed ``[row j, node i]``, the scene and the provenance as root
attributes, and the solve's statistics in group ``solver``; the root attribute ``complete`` is
written last.  Every name, shape and meaning is stated here once: `fcm_petsc.files.output` writes
through this module, `fcm_petsc.chains.initial` and `postprocess` read through it, and the tables of
``docs/output.md`` are generated from it (``python -m fcm_petsc.files.layout --markdown``).

Conventions are those of ``docs/model.md``: lengths in units of the mean free path λ, ``z`` the
depth below the surface (downwards), densities and stresses in units with a·D·f* = 1,
compression positive.

Pure Python and numpy, like `fcm_petsc.scene.reading`: no PETSc, MPI or h5py import, so that serial
readers stay light.  Functions taking a file ``f`` take an open ``h5py.File``.
"""
from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..physics import model

if TYPE_CHECKING:
    import h5py

#: Version of this layout; a reader refuses versions it does not know.
SCHEMA_VERSION = 1
#: Every version the writer has written, hence the versions the readers understand.
KNOWN_VERSIONS = (1,)
#: Root attribute, true, written after everything else: a file without it is incomplete.
COMPLETE = "complete"
#: Root attribute naming the HDF5 driver that wrote the file (``mpio`` in parallel).
HDF5_DRIVER = "hdf5_driver"
#: The group holding the solve's statistics.
SOLVER = "solver"
#: The stress components, each a dataset ``stress/<component>``.
STRESS_COMPONENTS = ("xx", "xz", "zz")
#: Scene keys a stored scene states explicitly, defaults or not (the readers use them).
STORED_SCENE_KEYS = {"domain": ("width", "depth", "spacing", "lateral"),
                     "loads": ("x", "force", "angle", "width")}


class LayoutError(ValueError):
    """A file is not a complete fcm-run output of a known schema version; the message is one
    line naming the problem (the reader adds the file's name)."""


@dataclass(frozen=True)
class Entry:
    """One dataset or attribute: its HDF5 ``name``, the ``kind`` of its values, its ``shape``
    (``()`` for a scalar; ``"nz"``, ``"nx"`` for the lattice's sizes, ``"n"`` for a length that
    varies), its ``meaning`` with units, and whether readers refuse a file without it."""
    name: str
    kind: str
    shape: tuple[int | str, ...]
    meaning: str
    required: bool = False

    def expected_shape(self, nz: int, nx: int) -> tuple[int, ...] | None:
        """The shape on an ``nz`` x ``nx`` lattice; None when a length varies."""
        sizes = {"nz": nz, "nx": nx}
        if any(isinstance(n, str) and n not in sizes for n in self.shape):
            return None
        return tuple(sizes.get(n, n) for n in self.shape)


def _item(kind: str, meaning: str, shape: tuple[int | str, ...] = (), required: bool = False,
          **default: Any) -> Any:
    """A field of the attribute records below, documented by its `Entry`."""
    return field(metadata={"kind": kind, "shape": shape, "meaning": meaning,
                           "required": required}, **default)


def entries(record: type) -> tuple[Entry, ...]:
    """The `Entry` of every field of one of the records below, in order."""
    return tuple(Entry(f.name, **f.metadata) for f in dataclasses.fields(record))


#: The field datasets, ``float64``, written block by block by every rank.
FIELDS = (
    Entry("P", "float64", ("nz", "nx", model.NDIR),
          "chain densities P_k, k = 0..5 along `directions`", True),
    Entry("x", "float64", ("nz", "nx"), "node abscissa (λ): x = (i + (j mod 2)/2) h on the "
          "triangular lattice, x = i h on a Cartesian grid", True),
    Entry("z", "float64", ("nz", "nx"), "node depth below the surface (λ): z = j h √3/2 on the "
          "triangular lattice, z = j h on a Cartesian grid", True),
    *(Entry(f"stress/{c}", "float64", ("nz", "nx"),
            f"σ_{c} = Σ_k n_k{c[0]} n_k{c[1]} P_k (compression positive)", True)
      for c in STRESS_COMPONENTS),
)
#: Field datasets a method writes beside `FIELDS`.
OPTIONAL_FIELDS = (
    Entry("J", "float64", ("nz", "nx", 2), "chain current J = Σ_k n_k (P_k − P_bg,k), (x, z): "
          "the unknown of the large-scale equations (`equations = \"large-scale\"`)"),
)


@dataclass(frozen=True, kw_only=True)
class RootAttributes:
    """The root attributes of an output file, but for `HDF5_DRIVER` and `COMPLETE` (the
    writer's: see `WRITER_ATTRIBUTES`)."""
    schema_version: int = _item("int64", "version of this layout", required=True,
                                default=SCHEMA_VERSION)
    scene: str = _item("string", "the scene as solved: TOML with every default filled in",
                       required=True)
    equations: str = _item("string", "the equations solved: `chains` (the six chain directions) "
                           "or `large-scale` (their constitutive limit)", default="chains")
    grid: str = _item("string", "the nodes: `triangular` (the chains' lattice) or `cartesian` "
                      "(the large-scale equations' grid)", default="triangular")
    background: np.ndarray = _item("float64", "uniform background densities P_k", (model.NDIR,),
                                   True)
    inflow_state: np.ndarray = _item(
        "float64", "densities entering through the bottom and open sides: the background's, or "
        "with `boundary = \"mean-load\"` the uniform state carrying the mean load", (model.NDIR,),
        default_factory=lambda: np.full(model.NDIR, np.nan))
    directions: np.ndarray = _item(
        "float64", "unit vectors n_k = (cos θ_k, −sin θ_k), θ_k = 60° k, in (x, z)",
        (model.NDIR, 2), True, default_factory=model.DIRECTIONS.copy)
    spacing: float = _item("float64", "node spacing h along x (λ)", required=True)
    nx: int = _item("int64", "nodes per row", required=True)
    nz: int = _item("int64", "rows", required=True)
    width: float = _item("float64", "domain width (λ)")
    depth: float = _item("float64", "domain depth (λ)")
    lateral: str = _item("string", "sides: `open`, `periodic` (period = width) or `wall` "
                         "(rigid, frictionless)")
    surface: str = _item("string", "surface condition: `traction` or `inflow`")
    bottom: str = _item("string", "bottom: `open` (upward chains enter with the background) or "
                        "`wall` (rigid, frictionless)", default="open")
    inactive_nodes: str = _item("string", "nodes outside a walled box (`last node of every odd "
                                "row`, whose P and stresses are NaN) or `none`", default="none")
    linearized: bool = _item("bool", "solved for the perturbation about the background")
    fcm_petsc_version: str = _item("string", "version of fcm-petsc", required=True)
    petsc_version: str = _item("string", "version of PETSc", required=True)
    petsc4py_version: str = _item("string", "version of petsc4py")
    mpi4py_version: str = _item("string", "version of mpi4py")
    h5py_version: str = _item("string", "version of h5py")
    numpy_version: str = _item("string", "version of numpy")
    mpi_size: int = _item("int64", "number of MPI ranks of the run", required=True)
    git_commit: str = _item("string", "commit of the code, `-dirty` if changed, else `unknown`",
                            required=True)
    petsc_options: str = _item("string", "every PETSc option in force, as `-name value` words",
                               required=True)
    command_line: str = _item("string", "the command that ran", required=True)
    initial_guess: str = _item("string", "absolute path of the file Newton started from, or empty")
    created: str = _item("string", "local time the file was written, ISO 8601")


#: The root attributes the writer adds itself.
WRITER_ATTRIBUTES = (
    Entry(HDF5_DRIVER, "string", (), "HDF5 driver that wrote the file (`mpio` in parallel)"),
    Entry(COMPLETE, "bool", (), "true, written after everything else", True),
)


@dataclass(frozen=True, kw_only=True)
class SolverAttributes:
    """The attributes of group `SOLVER`; also the body of the JSON sidecar."""
    converged: bool = _item("bool", "SNES converged and the final residual is finite",
                            required=True)
    reason: str = _item("string", "SNES converged reason, e.g. `CONVERGED_FNORM_ABS`",
                        required=True)
    linear_reason: str = _item("string", "KSP converged reason of the last linear solve")
    linear_problem: bool = _item("bool", "the scene is linear: one linear solve, no Newton")
    physical: bool = _item("bool", "finite and no density negative beyond round-off",
                           required=True)
    finite: bool = _item("bool", "every density is finite")
    newton_iterations: int = _item("int64", "Newton steps (1 for a linear scene)", required=True)
    jacobian_evaluations: int = _item("int64", "Jacobian assemblies")
    linear_iterations: int = _item("int64", "Krylov iterations, all steps", required=True)
    setup_seconds: float = _item("float64", "wall time of the set-up (s)", required=True)
    solve_seconds: float = _item("float64", "wall time of the solve (s)", required=True)
    unknowns: int = _item("int64", "6 nx nz", required=True)
    final_residual: float = _item("float64", "‖F‖₂ at the solution")
    min_density: float = _item("float64", "smallest chain density", required=True)
    min_density_location: np.ndarray = _item("float64", "x, z (λ) and chain k of `min_density`",
                                             (3,))
    max_density: float = _item("float64", "largest chain density")
    force_balance_deviation: float = _item(
        "float64", "largest |row force − surface row force| over the rows, either component "
        "(files before `surface_force` was written: − applied force)")
    surface_force: np.ndarray = _item(
        "float64", "force (x, z) the surface row transmits, h Σ_i (σ − σ_bg): the applied force "
        "with the traction surface, what the outgoing chains leave of it with the inflow one",
        (2,), default_factory=lambda: np.full(2, np.nan))
    wall_force: np.ndarray = _item(
        "float64", "surface row force − bottom row force (x, z): what the side walls take "
        "(open sides; round-off on a periodic slab)", (2,),
        default_factory=lambda: np.full(2, np.nan))
    multigrid: str = _item("string", "the multigrid hierarchy, one line per level")
    levels: int = _item("int64", "lattices solved on: the grid-sequencing ones and the fine one",
                        default=1)
    newton_iterations_all_levels: int = _item("int64", "Newton steps on every lattice",
                                              default=0)
    linear_iterations_all_levels: int = _item("int64", "Krylov iterations on every lattice",
                                              default=0)
    wall_seconds: float = _item("float64", "wall time of the whole solve, every lattice of the "
                                "grid sequencing included (s)", default=0.0)


@dataclass(frozen=True, kw_only=True)
class SolverSeries:
    """The datasets of group `SOLVER`."""
    residual_history: np.ndarray = _item(
        "float64", "‖F‖₂ before each Newton step and after the last of each SNES solve (the "
        "attempts of a load continuation one after the other, each once); for a linear scene, "
        "after its solve", ("n",), True)
    residual_solve: np.ndarray = _item(
        "int64", "the SNES solve each `residual_history` entry belongs to: 0 the full-load "
        "attempt, i the i-th load-continuation step", ("n",),
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    linear_iterations_per_step: np.ndarray = _item("int64", "Krylov iterations of each step",
                                                   ("n",))
    row_force_z: np.ndarray = _item("float64", "normal force through each row, "
                                    "h Σ_i (σ_zz − σ_zz,bg)", ("nz",))
    row_force_x: np.ndarray = _item("float64", "shear force through each row, "
                                    "h Σ_i (σ_xz − σ_xz,bg)", ("nz",))
    level_unknowns: np.ndarray = _item("int64", "unknowns of each lattice solved on, coarsest "
                                       "first, the fine one last", ("n",),
                                       default_factory=lambda: np.zeros(0, dtype=np.int64))
    level_newton_iterations: np.ndarray = _item(
        "int64", "Newton steps on each lattice, as `level_unknowns`", ("n",),
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    level_linear_iterations: np.ndarray = _item(
        "int64", "Krylov iterations on each lattice, as `level_unknowns`", ("n",),
        default_factory=lambda: np.zeros(0, dtype=np.int64))
    level_seconds: np.ndarray = _item(
        "float64", "wall time of each lattice's own set-up and solve (s), as `level_unknowns`",
        ("n",), default_factory=lambda: np.zeros(0))


# -- fcm-mc's ensemble: group `MONTE_CARLO`, in Monte-Carlo files only ----------------------
# (fcm_petsc.montecarlo; docs/monte-carlo.md).  There the fields are the ensemble means and
# group `SOLVER` says what the sampling did: no Newton steps, `converged` the stationarity and
# force-balance checks passed, `reason` how they ended.

#: The group of a Monte-Carlo file's ensemble statistics.
MONTE_CARLO = "monte_carlo"


@dataclass(frozen=True, kw_only=True)
class MonteCarloAttributes:
    """The attributes of group `MONTE_CARLO`."""
    omega: float = _item("float64", "Ω: chain quanta per unit density", required=True)
    seed: int = _item("int64", "seed; realisation r draws from SeedSequence(seed, "
                      "spawn_key=(r,))", required=True)
    realisations: int = _item("int64", "independent realisations in the ensemble",
                              required=True)
    burn_in: int = _item("int64", "steps of each realisation before recording")
    batches: int = _item("int64", "batch means per realisation")
    batch_steps: int = _item("int64", "steps per batch")
    standard_error_target: float = _item(
        "float64", "target relative standard error of σ_zz below the load centre on every "
        "plane (NaN: a fixed number of realisations)", default=math.nan)
    standard_error_reached: float = _item(
        "float64", "the largest relative standard error of σ_zz below the load centre on the "
        "planes", default=math.nan)
    spectral_radius: float = _item("float64", "ρ of the linearised mean-field map: a "
                                   "deviation of the mean decays like ρ^steps")
    relaxation_steps: float = _item("float64", "−1 / ln ρ (steps)")
    mean_field_iterations: int = _item("int64", "iterations of the mean-field map to its "
                                       "fixed point")
    traction_margin: float = _item(
        "float64", "smallest mean density the traction surface injects (b − outgoing partner); "
        "NaN with the inflow surface", default=math.nan)
    max_loss_probability: float = _item(
        "float64", "largest probability that a chain splits or merges in a step, at the "
        "mean-field census (must stay below 1)")
    traction_shortfall: float = _item(
        "float64", "largest share, over the realisations, of the prescribed traction force the "
        "surface did not transmit (the debt's growth over the load quanta); 0 with the inflow "
        "surface", default=0.0)
    stationary: bool = _item("bool", "no realisation's chain count drifts (every `halves_z` "
                             "within `halves_z_bound`) and no traction debt grows "
                             "(`traction_shortfall` at most 1 %)", required=True)
    halves_z_bound: float = _item("float64", "the bound on |halves_z| for a family-wise false "
                                  "alarm rate of 1e-3")
    ledger_residual: int = _item("int64", "largest |residual| of the integer momentum ledger "
                                 "over every region of rows 0..j and every realisation: 0 "
                                 "when force balance holds exactly", required=True)
    bulk_event_momentum: int = _item("int64", "|momentum| the node events changed off the walls, "
                                     "all steps and realisations: 0")
    traction_residual: int = _item("int64", "largest |residual| of the traction surface's count "
                                   "identity over the realisations: 0")
    clipped: int = _item("int64", "node checks whose probability exceeded 1 and was clipped "
                         "(the conditional mean is not exact there)")
    checks: int = _item("int64", "node checks, all recorded steps and realisations")
    autocorrelation_steps: float = _item(
        "float64", "median integrated autocorrelation time of the force on the probe node "
        "(steps)", default=math.nan)
    standard_error_ratio: float = _item(
        "float64", "median over nodes of σ_zz's standard error from the realisation means over "
        "that from the batch means (about 1 when the batches are independent)",
        default=math.nan)
    seconds: float = _item("float64", "wall time of the sampling (s)")
    realisations_per_second: float = _item("float64", "realisations per second of wall time, "
                                           "all ranks")
    steps_per_second: float = _item("float64", "steps per second per rank")
    force_unit: float = _item("float64", "vertical force on a node per oblique chain, 3 h / 4Ω "
                              "(stress units × λ)")
    force_bin_width: int = _item("int64", "oblique chains per bin of `force_counts`")
    rule: str = _item("string", "the process's rules, in words")


@dataclass(frozen=True, kw_only=True)
class MonteCarloSeries:
    """The datasets of group `MONTE_CARLO`."""
    P_se: np.ndarray = _item("float64", "standard error of `P` (batch means)",
                             ("nz", "nx", model.NDIR), True)
    stress_se_xx: np.ndarray = _item("float64", "standard error of `stress/xx`", ("nz", "nx"))
    stress_se_xz: np.ndarray = _item("float64", "standard error of `stress/xz`", ("nz", "nx"))
    stress_se_zz: np.ndarray = _item("float64", "standard error of `stress/zz`", ("nz", "nx"),
                                     True)
    P_mean_field: np.ndarray = _item(
        "float64", "the mean-field fixed point (the `explicit` scheme's solution) the "
        "realisations start from", ("nz", "nx", model.NDIR))
    cut_force: np.ndarray = _item(
        "float64", "force (x, z) carried down through the cut between rows j and j + 1, per "
        "unit length, counted chain by chain (exact per realisation)", ("n", 2))
    cut_force_se: np.ndarray = _item("float64", "standard error of `cut_force`", ("n", 2))
    batch_stress_zz: np.ndarray = _item(
        "float64", "σ_zz of every batch of every realisation, in order (for the standard "
        "errors of derived quantities; empty when too large)", ("n", "nz", "nx"))
    halves_z: np.ndarray = _item("float64", "stationarity statistic of each realisation's "
                                 "chain count", ("n",))
    debt_halves_z: np.ndarray = _item("float64", "the same of the traction debt, for "
                                      "information (NaN without)", ("n",))
    realisation_seconds: np.ndarray = _item("float64", "wall time of each realisation (s)",
                                            ("n",))
    plane_depths: np.ndarray = _item("float64", "depths of the force planes' rows (λ)", ("n",))
    plane_rows: np.ndarray = _item("int64", "rows of the force planes", ("n",))
    force_counts: np.ndarray = _item(
        "int64", "per plane and node, how often the node held b·`force_bin_width` ... "
        "(b + 1)·`force_bin_width` − 1 oblique chains (the last bin: that many or more); the "
        "node's vertical force is `force_unit` times the count", ("n", "nx", "n"))
    force_nodes: np.ndarray = _item("int8", "1 where `force_counts` holds a node's histogram "
                                    "(nodes off the walls)", ("n", "nx"))
    force_moments: np.ndarray = _item(
        "float64", "per plane, of the force on a node pooled over its nodes: mean, variance, "
        "skewness, excess kurtosis", ("n", 4))
    force_moments_normalised: np.ndarray = _item(
        "float64", "the same of f / ⟨f⟩, each node's force over its mean", ("n", 4))


MONTE_CARLO_ATTRIBUTES = entries(MonteCarloAttributes)
MONTE_CARLO_DATASETS = tuple(dataclasses.replace(e, name=f"{MONTE_CARLO}/{e.name}")
                             for e in entries(MonteCarloSeries))


def is_monte_carlo(f: h5py.File) -> bool:
    """True for a Monte-Carlo file (one with group `MONTE_CARLO`)."""
    return MONTE_CARLO in f


ROOT = entries(RootAttributes) + WRITER_ATTRIBUTES
SOLVER_ATTRIBUTES = entries(SolverAttributes)
#: Every dataset, by its path from the root.
DATASETS = FIELDS + OPTIONAL_FIELDS + tuple(dataclasses.replace(e, name=f"{SOLVER}/{e.name}")
                                            for e in entries(SolverSeries))


# -- writing ---------------------------------------------------------------------------------

def sidecar_paths(path: Path) -> dict[str, Path]:
    """The XDMF and JSON files written next to the HDF5 file ``path``."""
    return {"xmf": path.with_suffix(".xmf"), "json": path.with_suffix(".json")}


def field_values(P: np.ndarray, x: np.ndarray, z: np.ndarray) -> dict[str, np.ndarray]:
    """The `FIELDS` of densities ``P`` (..., 6) at nodes ``x, z`` (...), by name."""
    stress = model.stress(P)
    values = {"P": P, "x": x, "z": z, **{f"stress/{c}": stress[c] for c in STRESS_COMPONENTS}}
    return {e.name: np.ascontiguousarray(values[e.name], dtype=e.kind) for e in FIELDS}


def create_fields(f: h5py.File, nz: int, nx: int,
                  optional: tuple[str, ...] = ()) -> dict[str, h5py.Dataset]:
    """Create the `FIELDS` datasets of an ``nz`` x ``nx`` grid in ``f``, and the
    `OPTIONAL_FIELDS` named in ``optional``; return them by name."""
    chosen = FIELDS + tuple(e for e in OPTIONAL_FIELDS if e.name in optional)
    return {e.name: f.create_dataset(e.name, shape=e.expected_shape(nz, nx), dtype=e.kind)
            for e in chosen}


def write_metadata(f: h5py.File, root: RootAttributes, solver: SolverAttributes,
                   series: SolverSeries) -> None:
    """Write the root attributes (with `HDF5_DRIVER`) and group `SOLVER` into ``f``.

    Collective under the ``mpio`` driver: every rank passes the same values.
    """
    _write_record(f.attrs, root)
    f.attrs[HDF5_DRIVER] = f.driver
    group = f.create_group(SOLVER)
    _write_record(group.attrs, solver)
    for e in entries(SolverSeries):
        group.create_dataset(e.name, data=np.asarray(getattr(series, e.name), dtype=e.kind))


def mark_complete(f: h5py.File) -> None:
    """Set `COMPLETE`: the last write of a file, once everything else is in it."""
    f.attrs[COMPLETE] = True


def _write_record(attrs, record) -> None:
    """Write ``record``'s fields as attributes, numbers in their `Entry`'s kind."""
    for e in entries(type(record)):
        value = getattr(record, e.name)
        attrs[e.name] = value if e.kind == "string" else np.asarray(value, dtype=e.kind)


def summary(path: Path, nz: int, nx: int, solver: SolverAttributes) -> dict[str, Any]:
    """The JSON sidecar: the HDF5 file's name, the lattice size and `SolverAttributes`."""
    return {"file": str(path), "nz": nz, "nx": nx, **plain(solver, strict_json=True)}


def xdmf(h5_name: str, nz: int, nx: int, optional: tuple[str, ...] = ()) -> str:
    """XDMF 2 text exposing ``P0..P5``, the stresses and, where written (``optional``), the
    current's components ``Jx``, ``Jz`` on the 2DSMesh of ``x``, ``z``."""
    def data(path: str, dims: str) -> str:
        return (f'<DataItem Dimensions="{dims}" NumberType="Float" Precision="8" '
                f'Format="HDF">{h5_name}:/{path}</DataItem>')

    def component(name: str, dataset: str, k: int, n: int) -> str:
        return (f'<Attribute Name="{name}" AttributeType="Scalar" Center="Node">'
                f'<DataItem ItemType="HyperSlab" Dimensions="{nz} {nx}" Type="HyperSlab">'
                f'<DataItem Dimensions="3 3" Format="XML">0 0 {k} 1 1 1 {nz} {nx} 1</DataItem>'
                f'{data(dataset, f"{nz} {nx} {n}")}</DataItem></Attribute>')

    attrs = [component(f"P{k}", "P", k, model.NDIR) for k in range(model.NDIR)]
    if "J" in optional:
        attrs += [component(f"J{c}", "J", k, 2) for k, c in enumerate("xz")]
    attrs += [f'<Attribute Name="stress_{c}" AttributeType="Scalar" Center="Node">'
              f'{data(f"stress/{c}", f"{nz} {nx}")}</Attribute>' for c in STRESS_COMPONENTS]
    body = "\n      ".join(attrs)
    return f"""<?xml version="1.0" ?>
<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>
<Xdmf Version="2.0">
  <Domain>
    <Grid Name="fcm" GridType="Uniform">
      <Topology TopologyType="2DSMesh" Dimensions="{nz} {nx}"/>
      <Geometry GeometryType="X_Y">
        {data("x", f"{nz} {nx}")}
        {data("z", f"{nz} {nx}")}
      </Geometry>
      {body}
    </Grid>
  </Domain>
</Xdmf>
"""


def plain(value: Any, *, strict_json: bool = False) -> Any:
    """``value`` in built-in Python types: dataclasses and mappings as dicts, sequences and
    arrays as lists, numpy scalars as Python numbers, bytes decoded.  With ``strict_json``
    NaN and infinities become None, so that `json.dumps` writes standard JSON."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): plain(v, strict_json=strict_json) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [plain(v, strict_json=strict_json) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):
        return value.decode()
    if strict_json and isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# -- the documentation ----------------------------------------------------------------------

#: The generated part of ``docs/output.md`` lies between these lines.
MARKDOWN_BEGIN = "<!-- tables generated by `python -m fcm_petsc.files.layout --markdown docs/output.md` -->"
MARKDOWN_END = "<!-- end of generated tables -->"


def markdown() -> str:
    """Markdown tables of the datasets and attributes (the generated part of docs/output.md)."""
    def table(title: str, rows: tuple[Entry, ...]) -> list[str]:
        lines = [f"### {title}", "", "| name | type | shape | meaning | required |",
                 "|---|---|---|---|---|"]
        for e in rows:
            shape = "(" + ", ".join(map(str, e.shape)) + ("," if len(e.shape) == 1 else "") + ")"
            meaning = e.meaning.replace("|", "\\|")
            lines.append(f"| `{e.name}` | {e.kind} | {shape if e.shape else 'scalar'} | "
                         f"{meaning} | {'yes' if e.required else ''} |")
        return lines + [""]

    lines = [MARKDOWN_BEGIN, "", f"Schema version {SCHEMA_VERSION}.", ""]
    lines += table("Datasets", DATASETS)
    lines += table("Root attributes", ROOT)
    lines += table(f"Attributes of group `{SOLVER}`", SOLVER_ATTRIBUTES)
    lines += ["Monte-Carlo files (`fcm-mc`, [monte-carlo.md](monte-carlo.md)) hold the same "
              "datasets and attributes, the fields being the ensemble means, and a group "
              f"`{MONTE_CARLO}`:", ""]
    lines += table(f"Datasets of group `{MONTE_CARLO}`", MONTE_CARLO_DATASETS)
    lines += table(f"Attributes of group `{MONTE_CARLO}`", MONTE_CARLO_ATTRIBUTES)
    return "\n".join(lines + [MARKDOWN_END]) + "\n"


def replace_generated(page: str) -> str:
    """``page`` with its generated part (between the marker lines) made current."""
    head, begin, rest = page.partition(MARKDOWN_BEGIN)
    _, end, tail = rest.partition(MARKDOWN_END)
    if not (begin and end):
        raise ValueError("the page lacks the marker lines of the generated tables")
    return head + markdown().rstrip("\n") + tail


def main(argv: list[str] | None = None) -> int:
    """``python -m fcm_petsc.files.layout --markdown [PAGE]``: print the tables, or update PAGE."""
    import argparse
    p = argparse.ArgumentParser(prog="python -m fcm_petsc.files.layout", description=main.__doc__)
    p.add_argument("--markdown", nargs="?", const="-", required=True, metavar="PAGE",
                   help="print the Markdown tables, or rewrite them in PAGE")
    page = p.parse_args(argv).markdown
    if page == "-":
        sys.stdout.write(markdown())
    else:
        Path(page).write_text(replace_generated(Path(page).read_text()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
