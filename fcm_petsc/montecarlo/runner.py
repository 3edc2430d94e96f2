"""One Monte-Carlo run of a scene: check, find the mean field, sample, write.

Collective over an mpi4py communicator: every rank calls :func:`run` with the same arguments;
realisations are spread over the ranks (:mod:`.ensemble`) and rank 0 writes the file.
``fcm-mc`` (:mod:`fcm_petsc.app.mc_cli`) is a thin layer on it.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..chains.numerics import SCHEMES
from ..chains.problem import Problem
from ..errors import EXIT_OK, EXIT_UNPHYSICAL, FcmError, SceneError, one_line
from ..files import provenance
from ..files.layout import (MonteCarloAttributes, MonteCarloSeries, RootAttributes,
                            SolverAttributes, SolverSeries)
from ..files.output import check_writable
from ..physics import model
from ..scene import Scene, load_scene
from ..scene.schema import AUTO, MC_MAX_REALISATIONS
from ..version import __version__
from . import output
from .ensemble import Ensemble, run_ensemble
from .lattice import MonteCarloLattice
from .process import NoStationaryState, Process, stability_limit
from .realisation import Plan, halves_dof
from .stats import histogram_moments, sidak_bound

#: Burn-in and batch length of ``steps = burn_in = "auto"``, in relaxation times −1/ln ρ of
#: the mean (docs/monte-carlo.md, "Stationarity"); at least the minimum steps.
BURN_IN_RELAXATIONS, BATCH_RELAXATIONS = 4.0, 2.0
MIN_BATCH_STEPS, MIN_BURN_IN = 20, 20
#: Largest histogram (bins per plane and node) and batch record (values) a file holds.
MAX_BINS = 4000
MAX_BATCH_VALUES = 2 ** 24
#: Family-wise false alarm rate of the stationarity check.
STATIONARITY_ALPHA = 1e-3
#: Largest share of the prescribed traction force the surface may leave untransmitted over
#: a realisation's recorded steps (the debt's growth over the load quanta): a debt that grows
#: means the incoming density is not positive after all.  (A stationary debt has rare large
#: excursions, so a t statistic on it alarms falsely; its growth against the load does not.)
MAX_SHORTFALL = 0.01
#: Realisations between two looks at a standard-error target (rank-count independent).
TARGET_STEP = 4


#: A scene fcm-mc cannot sample as given (exit 2): the message names the fix.
MonteCarloInputError = SceneError


class NoStationaryStateError(Exception):
    """The process has no stationary state (``fcm-mc`` exits 3): its mean grows.  Not an
    :class:`~fcm_petsc.errors.FcmError`: fcm-run never raises it, and its exit-status table
    (``python -m fcm_petsc.errors --markdown``) lists fcm-run's errors only."""
    exit_status = EXIT_UNPHYSICAL

    def __init__(self, message: str):
        super().__init__(one_line(message))


@dataclass
class MonteCarloResult:
    """What a run produced (rank 0; elsewhere ``ensemble`` is None)."""
    scene: Scene
    path: Path
    ensemble: Ensemble | None
    attributes: MonteCarloAttributes | None
    status: int


def rank0_print(line: str) -> None:
    """Print on rank 0 of the world communicator."""
    from mpi4py import MPI
    if MPI.COMM_WORLD.rank == 0:
        print(line, flush=True)


def output_path(scene: Scene, output_file: str | os.PathLike | None) -> Path:
    """``output_file`` if given, else the scene's ``[output] file``, else the scene file's
    name with ``.h5`` in the working directory."""
    if output_file is not None:
        return Path(output_file)
    if scene.output.file is not None:
        return Path(scene.output.file)
    stem = Path(scene.source).stem if scene.source and not scene.source.startswith("<") else "fcm"
    return Path(f"{stem}.h5")


def with_overrides(scene: Scene, **overrides: Any) -> Scene:
    """``scene`` with ``[monte_carlo]`` keys replaced (None: kept), checked as the reader
    checks them; a scene without the table gets one (``omega`` must then be given).  A
    standard-error target given to a scene without one allows up to `MC_MAX_REALISATIONS`
    realisations unless ``realisations`` is given too."""
    given = {k: v for k, v in overrides.items() if v is not None}
    if not given:
        return scene
    import tomllib
    from ..scene import scene_from_dict
    table = tomllib.loads(scene.to_toml())
    mc = table.setdefault("monte_carlo", {})
    if ("standard_error" in given and "realisations" not in given
            and (scene.monte_carlo is None or scene.monte_carlo.standard_error is None)):
        mc["realisations"] = MC_MAX_REALISATIONS
    mc.update(given)
    return dataclasses.replace(scene_from_dict(table, scene.source), source=scene.source)


def check_scene(scene: Scene) -> None:
    """Refuse (:class:`MonteCarloInputError`) what fcm-mc cannot sample, before anything runs."""
    src, m, d = scene.source, scene.model, scene.domain
    if scene.monte_carlo is None:
        raise MonteCarloInputError(f"{src}: [monte_carlo]: fcm-mc needs this table with at least "
                                   "omega = Ω (chain quanta per unit density; docs/monte-carlo.md)")
    if m.equations != "chains":
        raise MonteCarloInputError(f"{src}: [model] equations = {m.equations!r}: fcm-mc samples "
                                   "the chains themselves: remove the key (or run fcm-run)")
    if m.linearize:
        raise MonteCarloInputError(f"{src}: [model] linearize = true: a linearised model has no "
                                   "chains to simulate (its rates can be negative): remove it")
    limit = stability_limit(np.asarray(m.background), m.merge_weight, m.merging)
    if d.spacing > limit * (1 + 1e-12):
        raise MonteCarloInputError(
            f"{src}: [domain] spacing = {d.spacing!r}: the mean of the chains follows the "
            f"explicit scheme, unstable on this background beyond spacing {limit:.4g} (a "
            f"deviation grows every step): use spacing <= {math.floor(limit * 1e4) / 1e4:g}")


def run(scene: Scene | str | os.PathLike, output_file: str | os.PathLike | None = None, *,
        overwrite: bool = False, comm=None, log: Callable[[str], None] = rank0_print,
        overrides: dict[str, Any] | None = None) -> MonteCarloResult:
    """Sample ``scene`` (a Scene or a scene file) and write its file.

    ``overrides``: ``[monte_carlo]`` keys replacing the scene's (``omega``, ``realisations``,
    ``seed``, ``standard_error``).  Raises :class:`~fcm_petsc.errors.SceneError` (bad or
    refused input, exit 2), :class:`~fcm_petsc.errors.OutputError`, or
    :class:`NoStationaryStateError` (no stationary state; the file is kept with
    ``stationary = false`` when a realisation drifted, nothing is written when the mean
    grows).
    """
    if comm is None:
        from mpi4py import MPI
        comm = MPI.COMM_WORLD
    t_setup = time.perf_counter()
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    scene = with_overrides(scene, **(overrides or {}))
    check_scene(scene)
    mc = scene.monte_carlo
    path = output_path(scene, output_file)
    error = None
    if comm.rank == 0:
        try:
            check_writable(path, overwrite)
        except FcmError as exc:
            error = exc
    error = comm.bcast(error, root=0)
    if error is not None:
        raise error
    for note in ignored_keys(scene):
        log(f"fcm-mc: note: {note}")
    problem = Problem.from_scene(scene)
    lattice = MonteCarloLattice.for_domain(scene.domain)
    proc = Process.build(lattice, problem, mc.omega)
    _check_injections(scene, proc)
    nz, nx = lattice.shape
    log(f"fcm-mc {__version__}: {scene.source}: {nx} × {nz} lattice (nx × nz), spacing "
        f"{lattice.h:g}, Ω = {mc.omega:g}, {comm.size} rank(s)")
    try:
        U, _, iterations = proc.mean_field()
        rho = proc.spectral_radius(U)
        if rho >= 1.0:
            raise NoStationaryState(f"the mean-field fixed point is unstable (ρ = {rho:.6f})",
                                    rho)
    except NoStationaryState as exc:
        raise _no_stationary_state(scene, str(exc)) from None
    loss = proc.loss_probability(U)
    worst = int(np.argmax(np.where(lattice.active, loss.max(axis=0), -1)))
    if loss[:, worst].max() > 1.0:
        raise MonteCarloInputError(
            f"{scene.source}: [domain] spacing = {lattice.h!r}: at x = {lattice.x[worst]:.4g}, "
            f"z = {lattice.z[worst]:.4g} a chain would split or merge with probability "
            f"{loss[:, worst].max():.3g} > 1 per step (h × loss rate): use a smaller spacing")
    margin, at = proc.traction_margin(U)
    if margin <= 0.0:
        raise MonteCarloInputError(
            f"{scene.source}: [domain] surface = \"traction\": at x = {lattice.x[at]:.4g} the "
            f"chains leaving through the surface would carry more force than the traction "
            f"prescribes (incoming density {margin:.3g} <= 0), and no process injects negative "
            "chains: use surface = \"inflow\", a background, or a smaller load "
            "(docs/monte-carlo.md, \"The traction surface\")")
    tau = -1.0 / math.log(rho) if 0 < rho < 1 else 0.0
    plan = _plan(scene, proc, U, tau)
    reference = np.nan_to_num(lattice.fold(U))
    log(f"fcm-mc: mean field in {iterations} iterations, ρ = {rho:.6f} (relaxation "
        f"{tau:.1f} steps); {plan.burn_in} burn-in + {plan.batches} × {plan.batch_steps} "
        f"recorded steps per realisation")
    keep = (mc.realisations * plan.batches * lattice.n_nodes) <= MAX_BATCH_VALUES
    setup_seconds = time.perf_counter() - t_setup
    t0 = time.perf_counter()
    ens = run_ensemble(proc, plan, U, reference, _schedule(scene, lattice), comm, log, keep)
    seconds = time.perf_counter() - t0
    status, attrs, error = EXIT_OK, None, None
    if comm.rank == 0:
        try:
            attrs, status = _write(path, scene, proc, plan, U, rho, iterations, margin, loss,
                                   ens, seconds, setup_seconds, comm.size, log)
        except FcmError as exc:          # (the other ranks must hear of it, not wait)
            error = exc
    status, error = comm.bcast((status, error), root=0)
    if error is not None:
        raise error
    return MonteCarloResult(scene, path, ens, attrs, status)


def ignored_keys(scene: Scene) -> list[str]:
    """Keys of the scene that do not apply to a Monte-Carlo run, in words."""
    notes = []
    if scene.numerics.scheme not in (SCHEMES[0], "explicit"):
        notes.append(f"[numerics] scheme = \"{scene.numerics.scheme}\" is the continuum's; the "
                     "ensemble mean follows the explicit scheme (θ = 0) whatever it says")
    if scene.solver:
        notes.append("[solver] holds PETSc options, which fcm-mc does not use")
    return notes


def _check_injections(scene: Scene, proc: Process) -> None:
    """An inflow surface or a boundary state must inject non-negative densities."""
    neg = proc.b < -1e-12
    if neg.any():
        k, node = (int(i[0]) for i in np.nonzero(neg))
        L = proc.lattice
        raise MonteCarloInputError(
            f"{scene.source}: chain {k} would enter at x = {L.x[node]:.4g}, z = "
            f"{L.z[node]:.4g} with the negative density {proc.b[k, node]:.3g}, which no process "
            "injects: use a load closer to the normal, or the traction surface")


def _no_stationary_state(scene: Scene, why: str) -> Exception:
    """Why the mean grows: splitting without a stressed background multiplies chains (no
    stationary state, exit 3); about a stressed background the explicit scheme is unstable at
    this spacing under the load's loss rates (exit 2: a smaller spacing)."""
    m = scene.model
    if not m.merging or not any(m.background):
        return NoStationaryStateError(
            f"{scene.source}: no stationary state: {why} (splitting alone multiplies chains, "
            "and a box more than about two mean free paths wide and deep keeps more than it "
            "loses: use a smaller box, merging, or a background); nothing written")
    return MonteCarloInputError(
        f"{scene.source}: [domain] spacing = {scene.domain.spacing!r}: {why}: the explicit "
        "scheme the chains' mean follows is unstable at this spacing under the load's loss "
        "rates: use a smaller spacing")


def _plan(scene: Scene, proc: Process, U: np.ndarray, tau: float) -> Plan:
    mc, L = scene.monte_carlo, proc.lattice
    batch_steps = (mc.steps // mc.batches if mc.steps != AUTO
                   else max(MIN_BATCH_STEPS, math.ceil(BATCH_RELAXATIONS * tau)))
    burn_in = mc.burn_in if mc.burn_in != AUTO else max(MIN_BURN_IN,
                                                        math.ceil(BURN_IN_RELAXATIONS * tau))
    rows = tuple(L.nearest_row(d) for d in mc.planes)
    oblique = U[1] + U[2] + U[4] + U[5]
    top = max([float(np.max(oblique[L.histogram_nodes(r)], initial=0.0)) for r in rows],
              default=0.0) * mc.omega
    cap = math.ceil(2.0 * top + 10.0 * math.sqrt(top) + 20.0)
    width = max(1, math.ceil(cap / MAX_BINS))
    probe = -1
    if rows:
        nodes = L.histogram_nodes(rows[0])
        if nodes.size:
            probe = int(nodes[np.argmin(np.abs(L.x[nodes] - _centre(scene)))])
    return Plan(mc.seed, burn_in, mc.batches, batch_steps, rows, math.ceil(cap / width) + 1,
                width, probe)


def _centre(scene: Scene) -> float:
    loads = [ld for ld in scene.loads if ld.force > 0]
    if loads:
        return sum(ld.force * ld.x for ld in loads) / sum(ld.force for ld in loads)
    return 0.5 * scene.domain.width


def target_nodes(scene: Scene, lattice: MonteCarloLattice) -> np.ndarray:
    """The nodes whose σ_zz a standard-error target is about: below the load centre (the box
    centre without loads) on every force plane (or on the middle row without planes)."""
    rows = [lattice.nearest_row(d) for d in scene.monte_carlo.planes] or [lattice.nz // 2]
    out = []
    for r in rows:
        nodes = lattice.histogram_nodes(r)
        if nodes.size:
            out.append(int(nodes[np.argmin(np.abs(lattice.x[nodes] - _centre(scene)))]))
    return np.array(out, dtype=np.int64)


def relative_error(ens: Ensemble, nodes: np.ndarray) -> float:
    """The largest relative standard error of σ_zz at ``nodes``."""
    mean, se = ens.stress
    return float(np.max(se[2, nodes] / np.abs(mean[2, nodes]))) if nodes.size else math.nan


def _schedule(scene: Scene, lattice: MonteCarloLattice) -> Callable[[Ensemble], int]:
    """How many realisations the ensemble should have, asked after each round (rank 0): a
    fixed number, or with a target: 4, then in steps of 4 to the count the standard error's
    1/√R law predicts, at most twice as many per round and at most ``realisations``."""
    mc = scene.monte_carlo
    if mc.standard_error is None:
        return lambda ens: mc.realisations
    nodes = target_nodes(scene, lattice)

    def next_count(ens: Ensemble) -> int:
        n = ens.count
        if n == 0:
            return min(TARGET_STEP, mc.realisations)
        se = relative_error(ens, nodes)
        if not se > mc.standard_error:
            return n
        want = math.ceil(n * (se / mc.standard_error) ** 2 * 1.05)
        want = TARGET_STEP * math.ceil(min(want, 2 * n) / TARGET_STEP)
        return min(max(want, n + TARGET_STEP), mc.realisations)
    return next_count


def _write(path: Path, scene: Scene, proc: Process, plan: Plan, U: np.ndarray, rho: float,
           iterations: int, margin: float, loss: np.ndarray, ens: Ensemble, seconds: float,
           setup_seconds: float, ranks: int, log: Callable[[str], None]) -> tuple[Any, int]:
    """Rank 0: the file's records from the ensemble, the file, the closing lines."""
    L, mc = proc.lattice, scene.monte_carlo
    nz, nx = L.shape
    grid = lambda a: np.moveaxis(a, 0, -1).reshape(nz, nx, -1)      # (c, N) -> (nz, nx, c)
    P, P_se = ens.densities
    S, S_se = ens.stress
    cut, cut_se = ens.cut_force
    reals = ens.realisations
    R = len(reals)
    halves = np.array([r["halves_z"] for r in reals])
    debt_z = np.array([r["debt_halves_z"] for r in reals])
    bound = sidak_bound(R, halves_dof(plan.steps, plan.batch_steps), STATIONARITY_ALPHA)
    worst = float(np.max(np.abs(halves)))
    shortfall = max(r["shortfall"] for r in reals)
    stationary = bool(worst <= bound and shortfall <= MAX_SHORTFALL)
    ledger = max(r["ledger"] for r in reals)
    traction = max(abs(r["traction"]) for r in reals)
    bulk = ens.total("bulk_events")
    exact = ledger == 0 and traction == 0 and bulk == 0
    clipped, checks = ens.total("clipped"), ens.total("checks")
    # force distributions
    hist = ens.hist
    depths = np.array([L.z[r * nx] for r in plan.plane_rows], dtype=float)
    nodes = np.zeros((len(plan.plane_rows), nx), dtype=np.int8)
    moments = np.full((len(plan.plane_rows), 4), np.nan)
    normalised = np.full_like(moments, np.nan)
    unit = 3.0 * L.h / (4.0 * mc.omega)
    centres = unit * (np.arange(plan.bins) * plan.bin_width + 0.5 * (plan.bin_width - 1))
    for p, row in enumerate(plan.plane_rows):
        cols = L.col[L.histogram_nodes(row)]
        nodes[p, cols] = 1
        counts = hist[p, cols]
        moments[p] = histogram_moments(centres, counts.sum(axis=0))
        means = (counts * centres).sum(axis=1) / np.maximum(counts.sum(axis=1), 1)
        ok = means > 0
        if ok.any():
            scaled = (centres[None, :] / means[ok, None]).ravel()
            normalised[p] = histogram_moments(scaled, counts[ok].ravel())
    taus = [r["tau"] for r in reals if np.isfinite(r["tau"])]
    real_se = ens.realisation_stress_error
    ratio = (float(np.nanmedian(real_se[2] / np.where(S_se[2] > 0, S_se[2], np.nan)))
             if R >= 3 else math.nan)
    targets = target_nodes(scene, L)
    steps_total = R * (plan.burn_in + plan.steps)
    attrs = MonteCarloAttributes(
        omega=mc.omega, seed=mc.seed, realisations=R, burn_in=plan.burn_in,
        batches=plan.batches, batch_steps=plan.batch_steps,
        standard_error_target=math.nan if mc.standard_error is None else mc.standard_error,
        standard_error_reached=relative_error(ens, targets),
        spectral_radius=rho, relaxation_steps=-1 / math.log(rho) if 0 < rho < 1 else 0.0,
        mean_field_iterations=iterations,
        traction_margin=margin if math.isfinite(margin) else math.nan,
        max_loss_probability=float(np.max(np.where(L.active, loss, 0.0))),
        traction_shortfall=shortfall,
        stationary=stationary, halves_z_bound=bound, ledger_residual=ledger,
        bulk_event_momentum=bulk, traction_residual=traction, clipped=clipped, checks=checks,
        autocorrelation_steps=float(np.median(taus)) if taus else math.nan,
        standard_error_ratio=ratio, seconds=seconds,
        realisations_per_second=R / seconds if seconds > 0 else math.nan,
        steps_per_second=steps_total / (seconds * ranks) if seconds > 0 else math.nan,
        force_unit=unit, force_bin_width=plan.bin_width,
        rule=("split-then-move: each chain splits into k ± 1 with probability h/(1 − P(merge)), "
              f"each pair 120 degrees apart merges with probability h φ0 / Ω = {proc.p:.6g} "
              "(wall nodes: the folded extension's merges), then every chain moves one edge"))
    batch_zz = (np.stack(ens.batch_stress_zz) if ens.batch_stress_zz
                else np.zeros((0, nz, nx)))
    series = MonteCarloSeries(
        P_se=grid(P_se), stress_se_xx=S_se[0].reshape(nz, nx), stress_se_xz=S_se[1].reshape(nz, nx),
        stress_se_zz=S_se[2].reshape(nz, nx), P_mean_field=grid(L.fold(U)),
        cut_force=cut, cut_force_se=cut_se, batch_stress_zz=batch_zz, halves_z=halves,
        debt_halves_z=debt_z, realisation_seconds=[r["seconds"] for r in reals],
        plane_depths=depths, plane_rows=list(plan.plane_rows), force_counts=hist,
        force_nodes=nodes, force_moments=moments, force_moments_normalised=normalised)
    # the solver group: what the sampling did, and the mean's checks (as fcm-run's)
    Pg = grid(P)
    bg = model.stress(np.asarray(scene.model.background, dtype=float))
    w = L.weight.reshape(nz, nx)
    rows = {c: L.h * np.where(w > 0, w * (S[i].reshape(nz, nx) - bg[c]), 0.0).sum(axis=1)
            for i, c in ((1, "xz"), (2, "zz"))}
    act = L.active.reshape(nz, nx)
    flat = Pg[act]
    where = np.unravel_index(int(np.argmin(flat)), flat.shape)
    xs, zs = L.x.reshape(nz, nx)[act], L.z.reshape(nz, nx)[act]
    converged = stationary and exact
    reason = ("MONTE_CARLO_STATIONARY" if converged else
              "MONTE_CARLO_FORCE_LEDGER_BROKEN" if not exact else "MONTE_CARLO_DRIFT")
    solver = SolverAttributes(
        converged=converged, reason=reason, linear_reason="", linear_problem=not scene.model.merging,
        physical=bool(np.all(flat >= 0)), finite=bool(np.all(np.isfinite(flat))),
        newton_iterations=0, jacobian_evaluations=0, linear_iterations=0,
        setup_seconds=setup_seconds, solve_seconds=seconds, unknowns=6 * nz * nx,
        final_residual=math.nan, min_density=float(flat.min()),
        min_density_location=np.array([xs[where[0]], zs[where[0]], where[1]], dtype=float),
        max_density=float(flat.max()),
        force_balance_deviation=float(max(np.max(np.abs(rows["zz"] - rows["zz"][0])),
                                          np.max(np.abs(rows["xz"] - rows["xz"][0])))),
        surface_force=np.array([rows["xz"][0], rows["zz"][0]]),
        wall_force=np.array([rows["xz"][0] - rows["xz"][-1], rows["zz"][0] - rows["zz"][-1]]),
        multigrid="", levels=0, wall_seconds=setup_seconds + seconds)
    sseries = SolverSeries(residual_history=np.zeros(0), linear_iterations_per_step=np.zeros(0),
                           row_force_z=rows["zz"], row_force_x=rows["xz"])
    root = _root_attributes(scene, proc, ranks)
    output.write(path, Pg, L.x.reshape(nz, nx), L.z.reshape(nz, nx), root, solver, sseries,
                 attrs, series)
    se_line = (f"σ_zz standard error below the load centre: {attrs.standard_error_reached:.3g} "
               "(relative)")
    log(f"fcm-mc: {R} realisations in {seconds:.1f} s ({attrs.realisations_per_second:.3g} per "
        f"second, {attrs.steps_per_second:.4g} steps per second per rank); {se_line}; "
        f"force ledger residual {ledger} in every region of rows; clipped {clipped} of "
        f"{checks} node checks; wrote {path}")
    if clipped > 1e-4 * checks:
        log(f"fcm-mc: warning: {clipped / checks:.2%} of the node checks clipped a probability "
            "at 1 (a rare large census): the mean is not exactly the explicit scheme's there; "
            "a larger Ω or a smaller spacing removes it")
    status = EXIT_OK
    if not stationary:
        status = EXIT_UNPHYSICAL
        why = (f"a realisation's chain count drifts (|halves_z| {worst:.3g} > {bound:.3g})"
               if worst > bound else f"the traction debt grows ({shortfall:.2%} of the "
               "prescribed force not transmitted)")
        sys.stderr.write(f"fcm-mc: error: {scene.source}: no stationary state: {why}; kept "
                         f"{path} with stationary = false\n")
        sys.stderr.flush()
    return attrs, status


def _root_attributes(scene: Scene, proc: Process, ranks: int) -> RootAttributes:
    import mpi4py
    h5py = output._h5py()
    L = proc.lattice
    pb = proc.problem
    return RootAttributes(
        scene=scene.to_toml(), background=pb.background,
        inflow_state=pb.total_density(pb.inflow_state), spacing=L.h, nx=L.nx, nz=L.nz,
        width=scene.domain.width, depth=scene.domain.depth, lateral=scene.domain.lateral,
        surface=scene.domain.surface, bottom=scene.domain.bottom,
        inactive_nodes="last node of every odd row" if L.side_walls else "none",
        linearized=False, fcm_petsc_version=__version__,
        petsc_version="not used (fcm-mc)", petsc4py_version="not used (fcm-mc)",
        mpi4py_version=mpi4py.__version__, h5py_version=h5py.version.version,
        numpy_version=np.__version__, mpi_size=ranks, git_commit=provenance.git_commit(),
        petsc_options="", command_line=" ".join(sys.argv), initial_guess="",
        created=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
