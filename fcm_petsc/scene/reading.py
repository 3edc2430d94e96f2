"""Reading a scene file: TOML checked into the dataclasses of :mod:`.schema`.

`parse_scene`, `load_scene` and `scene_from_dict` check everything and raise `SceneError`, and
only `SceneError`, for bad input: a one-line message naming the source, the key, the value and
what is allowed (a near miss of a key or a choice gets a suggestion).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
import tomllib
from typing import Any, Callable

import numpy as np

from ..chains.geometry import ROW_FACTOR
from ..chains.numerics import SCHEMES, SURFACES
from ..errors import SceneError
from ..physics import model as fcm_model
from ..physics.loads import mean_load_state, net_force
from ..solve.config import FCM_OPTIONS
from .schema import (AUTO, BOTTOMS, BOUNDARIES, EFFECTS, EQUATIONS, LATERAL, MC_MAX_REALISATIONS,
                     MC_PLANE_FRACTIONS, MC_REALISATIONS, BackgroundSpec, Domain, Load, Model,
                     MonteCarlo, Numerics, Output, Scene)
from .text import is_text, kind_of, shown, toml_key, toml_value

_TABLES = ("domain", "model", "loads", "numerics", "solver", "output", "monte_carlo")
_OPTION_NAME = re.compile(r"[A-Za-z0-9_]+")
_REQUIRED = object()


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and check the scene file at ``path``."""
    name = os.fsdecode(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise SceneError(f"{name}: cannot read: {e.strerror or e}") from e
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"{name}: not UTF-8 text: {e.reason} at byte {e.start}") from e
    return parse_scene(text, name)


def parse_scene(text: str, source: str = "<string>") -> Scene:
    """Parse and check a scene given as TOML text; ``source`` names it in error messages."""
    try:
        data = tomllib.loads(text)
    # TOMLDecodeError is a ValueError; tomllib also lets through ValueError for integers beyond
    # Python's digit limit and RecursionError for deeply nested arrays and inline tables.
    except (ValueError, RecursionError) as e:
        raise SceneError(f"{source}: malformed TOML: {e}") from e
    return scene_from_dict(data, source)


def scene_from_dict(d: dict, source: str = "<dict>") -> Scene:
    """Check a scene given as a dict shaped like the TOML file; ``source`` names it in errors."""
    if not isinstance(d, dict):
        raise SceneError(f"{source}: a scene must be a table, got {kind_of(d)}")
    for name in d:
        if name not in _TABLES:
            raise SceneError(f"{source}: [{toml_key(name)}]: unknown table"
                             + _hint(name, _TABLES, _title, "expected tables"))
    domain_table = _Table(source, "[domain]", d.get("domain", {}),
                          ("width", "depth", "spacing", "lateral", "surface", "bottom",
                           "boundary"))
    domain = _read_domain(domain_table)
    model = _read_model(_Table(source, "[model]", d.get("model", {}),
                               ("equations", "effects", "merge_weight", "linearize",
                                "background")))
    _check_walls(source, domain, model)
    loads = d.get("loads", [])
    if not isinstance(loads, list):
        raise SceneError(f"{source}: [[loads]]: must be an array of tables, got {kind_of(loads)}")
    loads = tuple(_read_load(_Table(source, f"[[loads]] #{i}", load,
                                    ("x", "force", "angle", "width")), domain)
                  for i, load in enumerate(loads, start=1))
    numerics = _Table(source, "[numerics]", d.get("numerics", {}), ("scheme",))
    output = _Table(source, "[output]", d.get("output", {}), ("file",))
    return Scene(
        domain=_read_boundary(domain_table, domain, model, loads),
        model=model,
        loads=loads,
        numerics=Numerics(scheme=numerics.string("scheme", SCHEMES[0], SCHEMES)),
        solver=_read_solver(source, d.get("solver", {})),
        output=Output(file=_read_output_file(output)),
        monte_carlo=(_read_monte_carlo(_Table(source, "[monte_carlo]", d["monte_carlo"],
                                              _MC_KEYS), domain)
                     if "monte_carlo" in d else None),
        source=source,
    )


class _Table:
    """One table of a scene being read: typed access to its keys, errors that name them."""

    def __init__(self, source: str, where: str, data: Any, keys: tuple[str, ...]):
        self.source, self.where, self.data = source, where, data
        if not isinstance(data, dict):
            raise SceneError(f"{source}: {where}: must be a table, got {kind_of(data)} {shown(data)}")
        for key in data:
            if key not in keys:
                raise SceneError(f"{source}: {where} {toml_key(key)}: unknown key"
                                 + _hint(key, keys, str, "expected keys"))

    def error(self, key: str, value: Any, problem: str) -> SceneError:
        """The error for ``key = value`` in this table."""
        return SceneError(f"{self.source}: {self.where} {key} = {shown(value)}: {problem}")

    def require(self, key: str, value: Any, ok: bool, problem: str) -> None:
        """Raise the error for ``key = value`` unless ``ok``."""
        if not ok:
            raise self.error(key, value, problem)

    def get(self, key: str, default: Any = _REQUIRED) -> Any:
        """The raw value of ``key``, or ``default`` when absent (refused when required)."""
        if key in self.data:
            return self.data[key]
        if default is _REQUIRED:
            raise SceneError(f"{self.source}: {self.where} {key}: required key missing")
        return default

    def number(self, key: str, default: Any = _REQUIRED) -> float:
        """``key`` as a finite float (int or float accepted, bool refused)."""
        value = self.get(key, default)
        x = _finite_float(value)
        self.require(key, value, x is not None, f"must be a finite number, got {kind_of(value)}")
        return x

    def string(self, key: str, default: Any = _REQUIRED,
               choices: tuple[str, ...] | None = None) -> str:
        """``key`` as a string, one of ``choices`` when given."""
        value = self.get(key, default)
        self.require(key, value, is_text(value), f"must be a string, got {kind_of(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, value, "must be one of " + ", ".join(map(toml_value, choices))
                             + _hint(value, choices, toml_value, ""))
        return value

    def boolean(self, key: str, default: Any = _REQUIRED) -> bool:
        """``key`` as a bool (true or false, nothing else)."""
        value = self.get(key, default)
        self.require(key, value, isinstance(value, bool),
                     f"must be true or false, got {kind_of(value)}")
        return value


def _read_domain(t: _Table) -> Domain:
    width, depth, spacing = (t.number(key) for key in ("width", "depth", "spacing"))
    for key, value in (("width", width), ("depth", depth), ("spacing", spacing)):
        t.require(key, value, value > 0, "must be > 0")
    domain = Domain(width, depth, spacing, t.string("lateral", "open", LATERAL),
                    t.string("surface", "traction", SURFACES),
                    t.string("bottom", "open", BOTTOMS))
    # nothing holds such a slab sideways: the uniform perturbation (2, 1, -1, -2, -1, 1) about
    # the isotropic state (family A turned to the horizontal, to first order) is stress-free at
    # the top, mirror-symmetric at the bottom and periodic, so the Jacobian is singular
    t.require("bottom", domain.bottom, not (domain.periodic and domain.bottom_wall
                                            and domain.surface == "traction"),
              'with lateral = "periodic" and surface = "traction" the problem is singular (a '
              'uniform stress-free perturbation meets every condition): use lateral = "wall" '
              'or "open", or surface = "inflow"')
    # walls stand on lattice nodes: x = 0 and x = round(width/spacing)·spacing
    t.require("width", width, not domain.side_walls
              or abs(width / spacing - round(width / spacing)) <= 1e-9 * max(1.0, width / spacing),
              f'with lateral = "wall" it must be a multiple of spacing = {spacing!r} (the walls '
              f'stand on lattice nodes; width/spacing = {width / spacing:.6g})')
    try:
        nz, nx = domain.shape
    except OverflowError:
        raise t.error("spacing", spacing, f"spacing {spacing!r} is too small for a {width!r} x "
                                          f"{depth!r} domain: the lattice size overflows") from None
    # nx = round(width/h) (+1 when open) and nz = round(depth/(h √3/2)) + 1; round(1.5) = 2 and
    # round(3.5) = 4, so these ratios are the smallest that give 3 (open) or 4 (periodic) nodes.
    min_nx, x_ratio = (4, 3.5) if domain.periodic else (3, 1.5)
    if nz < 3 or nx < min_nx:
        limit = min(width / x_ratio, depth / (1.5 * ROW_FACTOR))
        raise t.error("spacing", spacing,
                      f"spacing {spacing!r} is larger than the domain allows: the lattice would "
                      f"have {nz} x {nx} nodes (rows x columns), at least 3 x {min_nx} needed"
                      f"{' with periodic sides' if domain.periodic else ''} "
                      f"(spacing at most about {limit:.3g})")
    return domain


def _read_boundary(t: _Table, domain: Domain, model: Model, loads: tuple["Load", ...]) -> Domain:
    """``domain`` with its ``boundary``: "mean-load" by default on a loaded periodic slab with
    the traction surface and the nonlinear model, checked to have a carrying state."""
    nonlinear = model.merging and not model.linearize
    loaded = any(load.force > 0 for load in loads)
    default = ("mean-load" if domain.periodic and domain.surface == "traction" and nonlinear
               and loaded else "background")
    boundary = t.string("boundary", default, BOUNDARIES)
    if boundary == "mean-load":
        t.require("boundary", boundary, domain.surface == "traction",
                  "needs the traction surface (an inflow surface does not fix the force it "
                  "transmits)")
        t.require("boundary", boundary, nonlinear,
                  "needs the nonlinear model with merging (the uniform states of splitting "
                  "alone or of the linearisation carry no extra stress)")
        state = mean_load_state(np.asarray(model.background), model.merge_weight, loads,
                                domain.period)
        fx, fz = net_force(loads)
        t.require("boundary", boundary, state is not None,
                  ("(the default on a loaded periodic slab) " if "boundary" not in t.data
                   else "") + "no non-negative uniform state near the background carries its "
                  f"stress plus the mean load (F_x, F_z)/W = ({fx / domain.period:.4g}, "
                  f"{fz / domain.period:.4g})" + (": far below the loads a periodic slab must "
                                                  "sit at such a state, so this one has no "
                                                  "steady state" if domain.periodic else ""))
    return dataclasses.replace(domain, boundary=boundary)


def _read_model(t: _Table) -> Model:
    effects = t.get("effects", list(EFFECTS))
    t.require("effects", effects, isinstance(effects, list),
              f"must be an array of strings, got {kind_of(effects)}")
    for name in effects:
        t.require("effects", effects, is_text(name),
                  f"must be an array of strings, got an element of type {kind_of(name)}")
        if name not in EFFECTS:
            raise t.error("effects", effects, f"unknown effect {toml_value(name)}, must be among "
                          + ", ".join(map(toml_value, EFFECTS)) + _hint(name, EFFECTS, toml_value, ""))
    t.require("effects", effects, len(set(effects)) == len(effects), "an effect is listed twice")
    t.require("effects", effects, "splitting" in effects, '"splitting" is required')
    effects = tuple(e for e in EFFECTS if e in effects)
    merge_weight = t.number("merge_weight", 1.0)
    t.require("merge_weight", merge_weight, 0 < merge_weight <= 1, "must be in (0, 1]")
    linearize = t.boolean("linearize", False)
    spec, background = _read_background(t, effects, merge_weight)
    equations = t.string("equations", EQUATIONS[0], EQUATIONS)
    return Model(effects, merge_weight, linearize, background, spec, equations)


def _read_background(t: _Table, effects: tuple[str, ...],
                     merge_weight: float) -> tuple[BackgroundSpec, tuple[float, ...]]:
    """The normalised background spec and its six densities, checked to satisfy S(P) = 0."""
    merging = "merging" in effects
    spec = t.get("background", "isotropic" if merging else "zero")
    allowed = '"isotropic", "zero", a table {family = "A" or "B", q = ...} or an array of 6 numbers'
    if is_text(spec):
        if spec not in ("isotropic", "zero"):
            raise t.error("background", spec,
                          f"must be {allowed}" + _hint(spec, ("isotropic", "zero"), toml_value, ""))
        t.require("background", spec, spec == "zero" or merging,
                  '"isotropic" needs "merging" in effects (without merging use "zero")')
        P = (fcm_model.isotropic_background(merge_weight) if spec == "isotropic"
             else np.zeros(fcm_model.NDIR))
    elif isinstance(spec, dict):
        family = _Table(t.source, "[model.background]", spec, ("family", "q"))
        name, q = family.string("family", choices=("A", "B")), family.number("q")
        family.require("q", q, q > 0, "must be > 0")
        spec = {"family": name, "q": q}
        with np.errstate(all="ignore"):
            P = fcm_model.family_background(name, np.float64(q))  # numpy: 1/q² may overflow to inf
    elif isinstance(spec, list):
        values = [_finite_float(v) for v in spec]
        t.require("background", spec, len(values) == fcm_model.NDIR and None not in values
                  and min(values) >= 0, "an explicit background must be an array of 6 finite "
                  "non-negative numbers")
        spec, P = values, np.array(values)
    else:
        raise t.error("background", spec, f"must be {allowed}, got {kind_of(spec)}")
    t.require("background", spec, bool(np.all(np.isfinite(P))),
              "gives non-finite densities: " + toml_value([float(p) for p in P]))
    with np.errstate(all="ignore"):
        try:
            uniform = fcm_model.is_uniform_solution(P, merge_weight, merging)
        except OverflowError:  # its tolerance scales with (max P)², a Python float
            raise t.error("background", spec, f"densities up to {float(np.max(P)):.3g} are too "
                                              "large to check S(P) = 0") from None
        residual = float(np.max(np.abs(fcm_model.source(P, merge_weight, merging))))
    t.require("background", spec, uniform,
              f"not a uniform state for effects {toml_value(list(effects))} with merge_weight = "
              f"{merge_weight!r}: max |S_k(P)| = {residual:.3g}, must be 0"
              + (" (families A and B are uniform states only with merging and merge_weight = 1)"
                 if isinstance(spec, dict) else ""))
    return spec, tuple(float(p) for p in P)


def _check_walls(source: str, domain: Domain, model: Model) -> None:
    """Refuse a background that a wall would not reflect into itself: the uniform state is a
    solution of a walled box only when it equals its mirror image in every wall."""
    P = np.asarray(model.background)
    for on, where, mirror, pairs in (
            (domain.side_walls, 'side walls (lateral = "wall")', fcm_model.MIRROR_X,
             "P0 = P3, P1 = P2, P4 = P5"),
            (domain.bottom_wall, 'a bottom wall (bottom = "wall")', fcm_model.MIRROR_Z,
             "P1 = P5, P2 = P4")):
        if on and not fcm_model.is_mirror_symmetric(P, mirror):
            raise SceneError(
                f"{source}: [model] background = {shown(model.background_spec)}: not a state of a "
                f"box with {where}: a wall reflects it into another state (needs {pairs}; "
                f"densities {toml_value([round(float(p), 6) for p in P])})")


def _read_load(t: _Table, domain: Domain) -> Load:
    load = Load(x=t.number("x"), force=t.number("force"), angle=t.number("angle", 90.0),
                width=t.number("width"))
    on_surface = 0 <= load.x < domain.width if domain.periodic else 0 <= load.x <= domain.width
    t.require("x", load.x, on_surface, f"load off the surface: must be in [0, {domain.width!r}"
                                        + (") (periodic sides)" if domain.periodic else "]"))
    t.require("force", load.force, load.force >= 0, "must be >= 0")
    t.require("angle", load.angle, 60 <= load.angle <= 120,
              "must be in [60, 120] (degrees from the surface, 90 = normal)")
    t.require("width", load.width, load.width >= 0, "must be >= 0 (0 = point load)")
    return load


def _read_solver(source: str, table: Any) -> dict[str, str]:
    """``[solver]`` as PETSc options; nested tables are joined with ``_`` (Firedrake style).

    Values of fcm-petsc's own options (`fcm_petsc.solve.config.FCM_OPTIONS`) are checked here."""
    if not isinstance(table, dict):
        raise SceneError(f"{source}: [solver]: must be a table, got {kind_of(table)}")
    options: dict[str, str] = {}
    _flatten_options(source, table, "", options)
    return options


def _flatten_options(source: str, table: dict, prefix: str, options: dict[str, str]) -> None:
    for key, value in table.items():
        name = prefix + key if isinstance(key, str) else prefix + toml_key(key)
        where = f"{source}: [solver] {toml_key(name)}"
        if not isinstance(key, str) or not _OPTION_NAME.fullmatch(key):
            hint = (f' (write "{key.lstrip("-")}", without the leading "-")'
                    if isinstance(key, str) and key.startswith("-") else "")
            raise SceneError(f"{where}: option names are made of letters, digits and _{hint}")
        if isinstance(value, dict):
            _flatten_options(source, value, name + "_", options)
            continue
        if name in options:
            raise SceneError(f"{where}: option given twice (nested tables are joined with _)")
        options[name] = _option_string(value, f"{where} = {shown(value)}")
        if name in FCM_OPTIONS:
            try:
                FCM_OPTIONS[name].parse(options[name])
            except ValueError as e:
                raise SceneError(f"{where} = {shown(value)}: {e}") from None


def _option_string(value: Any, where: str) -> str:
    """A TOML scalar as a PETSc option value: true -> "" (bare flag), floats with repr."""
    if isinstance(value, bool):
        return "" if value else "false"
    if isinstance(value, int):
        if not -2**63 <= value < 2**63:
            raise SceneError(f"{where}: integer does not fit in 64 bits")
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SceneError(f"{where}: must be finite")
        return repr(value)
    if is_text(value):
        return value
    raise SceneError(f"{where}: must be a string, number or boolean, got {kind_of(value)}")


def _read_output_file(t: _Table) -> str | None:
    file = t.get("file", None)
    if file is not None:
        t.require("file", file, is_text(file), f"must be a string, got {kind_of(file)}")
        t.require("file", file, file != "", "must not be empty")
    return file


# -- [monte_carlo] (fcm-mc's table; fcm-run reads and ignores it) -----------------------------

_MC_KEYS = ("omega", "realisations", "standard_error", "seed", "planes", "steps", "burn_in",
            "batches")
#: Largest Ω: a node's counts stay far inside int64, and what fcm-mc's time per step was
#: measured for.
MC_MAX_OMEGA = 1e6
MC_MAX_PLANES = 32


def _read_monte_carlo(t: _Table, domain: Domain) -> MonteCarlo:
    omega = t.number("omega")
    t.require("omega", omega, 0 < omega <= MC_MAX_OMEGA,
              f"must be in (0, {MC_MAX_OMEGA:g}] (chain quanta per unit density)")
    target = t.get("standard_error", None)
    if target is not None:
        target = t.number("standard_error")
        t.require("standard_error", target, 0 < target < 1,
                  "must be in (0, 1) (a relative standard error: 0.01 is 1 %)")
    realisations = _integer(t, "realisations", MC_REALISATIONS if target is None
                            else MC_MAX_REALISATIONS, 1, 10**6)
    seed = _integer(t, "seed", 0, 0, 2**63 - 1)
    batches = _integer(t, "batches", 10, 2, 1000)
    steps = _integer_or_auto(t, "steps", 1)
    t.require("steps", steps, steps == AUTO or steps % batches == 0,
              f"must be a multiple of batches = {batches} (each batch has steps / batches)")
    burn_in = _integer_or_auto(t, "burn_in", 0)
    bottom = (domain.shape[0] - 1) * domain.spacing * ROW_FACTOR
    default = [round(f * bottom, 6) for f in MC_PLANE_FRACTIONS]
    planes = t.get("planes", default)
    t.require("planes", planes, isinstance(planes, list) and len(planes) <= MC_MAX_PLANES,
              f"must be an array of at most {MC_MAX_PLANES} depths")
    values = [_finite_float(p) for p in planes]
    t.require("planes", planes, None not in values and all(0 <= p <= bottom for p in values),
              f"depths must be numbers in [0, {bottom:.6g}] (the last row's depth)")
    return MonteCarlo(omega, realisations, target, seed, tuple(values), steps, burn_in, batches)


def _integer(t: _Table, key: str, default: int, low: int, high: int) -> int:
    """``key`` as an integer in [low, high] (floats and bools refused)."""
    value = t.get(key, default)
    t.require(key, value, isinstance(value, int) and not isinstance(value, bool),
              f"must be an integer, got {kind_of(value)}")
    t.require(key, value, low <= value <= high, f"must be in [{low}, {high}]")
    return value


def _integer_or_auto(t: _Table, key: str, low: int) -> int | str:
    value = t.get(key, AUTO)
    if value == AUTO:
        return AUTO
    t.require(key, value, isinstance(value, int) and not isinstance(value, bool) and value >= low,
              f'must be "{AUTO}" or an integer >= {low}')
    return value


def _finite_float(value: Any) -> float | None:
    """``value`` as a finite float, or None unless it is a finite int or float (bools refused)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        x = float(value)
    except OverflowError:
        return None
    return x if math.isfinite(x) else None


def _title(name: str) -> str:
    return "[[loads]]" if name == "loads" else f"[{name}]"


def _hint(word: Any, choices: tuple[str, ...], show: Callable[[str], str], expected: str) -> str:
    """`` (did you mean X?)`` for a near miss of ``word`` among ``choices``, else the choices."""
    close = difflib.get_close_matches(word, choices, n=1) if isinstance(word, str) else []
    if close:
        return f" (did you mean {show(close[0])}?)"
    return f" ({expected}: {', '.join(map(show, choices))})" if expected else ""


