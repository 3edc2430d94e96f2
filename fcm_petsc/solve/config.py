"""fcm-petsc's own solver options (``-fcm_...``), resolved once into a frozen configuration.

:class:`SolverConfig` is the one place of these options: each field with an option's metadata
is the option ``-fcm_<field>`` (its type, default, range and meaning); :data:`FCM_OPTIONS` is
the table made from them (``fcm-run -help``, ``docs/options.md``, the scene's checks).  An entry
point resolves the configuration once (:meth:`SolverConfig.resolve`: the command line over the
scene's ``[solver]`` table over the defaults) and passes it down; nothing below reads these
options from PETSc's database.  A grid-sequencing solve gets its own configuration,
:meth:`SolverConfig.for_grid_sequencing`.  No PETSc import at module level.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

from ..errors import OptionError

#: Prefix of the options of the grid-sequencing solves' SNES, KSP and PC.
COARSE_PREFIX = "fcm_coarse_"


@dataclass(frozen=True)
class FcmOption:
    """One of fcm-petsc's own options: ``-name value`` of type ``kind`` (int or float).

    A value must be one of ``choices`` when given, else at least ``minimum`` (more than it when
    ``open_minimum``) and at most ``maximum``, where these are given.
    """
    name: str
    kind: type
    default: int | float
    help: str
    minimum: int | float | None = None
    maximum: int | float | None = None
    open_minimum: bool = False
    choices: tuple[int, ...] = ()

    @property
    def allowed(self) -> str:
        """What a value may be, e.g. ``an integer >= 0`` or ``a number in (0, 1]``."""
        if self.choices:
            return ", ".join(map(str, self.choices[:-1])) + f" or {self.choices[-1]}"
        what = "an integer" if self.kind is int else "a number"
        lo, hi = self.minimum, self.maximum
        if lo is not None and hi is not None:
            return f"{what} in {'(' if self.open_minimum else '['}{lo:g}, {hi:g}]"
        if lo is not None:
            return f"{what} {'>' if self.open_minimum else '>='} {lo:g}"
        return what if hi is None else f"{what} <= {hi:g}"

    def parse(self, text: str) -> int | float:
        """``text`` as a value of this option; ValueError ``must be ...`` if it is not one."""
        text = text.strip()
        try:
            if self.kind is int:
                if not _INTEGER.fullmatch(text):
                    raise ValueError
                value: int | float = int(text)
            else:
                value = float(text)
                if not math.isfinite(value) or "_" in text:
                    raise ValueError
        except ValueError:
            raise ValueError(f"must be {self.allowed}") from None
        if self.choices:
            ok = value in self.choices
        else:
            ok = ((self.minimum is None or value > self.minimum
                   or (value == self.minimum and not self.open_minimum))
                  and (self.maximum is None or value <= self.maximum))
        if not ok:
            raise ValueError(f"must be {self.allowed}")
        return value


_INTEGER = re.compile(r"[+-]?[0-9]+")


def _option(default: int | float, help: str, **limits: Any) -> Any:
    """A field of :class:`SolverConfig` that is the option ``-fcm_<field name>``."""
    return field(default=default, metadata={"help": help, **limits})


@dataclass(frozen=True)
class SolverConfig:
    """The values of fcm-petsc's own options for one solve (see the module docstring).

    ``options_prefix`` is the prefix of the solve's SNES, KSP and PC options, and
    ``grid_sequencing`` is true for a solve that only gives a finer lattice its start (its
    load continuation gives up at ``grid_sequence_min_step``; it may keep its multigrid
    hierarchy for the finer lattice); a ``private`` solve reads only options under its prefix.  ``given`` holds the options a user set (command line
    or scene), as text, for the output's record of the options in force.
    """
    mg_max_levels: int = _option(20, "most multigrid levels (1: no coarsening)", minimum=1)
    mg_coarse_nodes: int = _option(
        2000, "stop coarsening once a level has at most this many nodes", minimum=1)
    mg_rediscretize_spacing: float = _option(
        0.5, "rediscretise coarse levels up to this spacing (in λ), Galerkin R A P beyond "
        "(0: Galerkin on every coarse level)", minimum=0.0)
    mg_galerkin_cycles: int = _option(
        2, "coarse-level visits per visit of a level above a Galerkin level when the fine "
        "spacing is at most the rediscretise spacing (2: W-cycle there, 1: V-cycle)",
        choices=(1, 2))
    mg_keep_hierarchy: int = _option(
        1, "a grid-sequencing solve's multigrid hierarchy (lattices, transfers, matrices) is "
        "taken over by the next finer lattice's where that one rediscretises it (0: each "
        "solve builds its own)", choices=(0, 1))
    mg_coarse_lag: int = _option(
        3, "rebuild the multigrid's coarse operators at every N-th Newton step of a solve, "
        "the first included (1: every step); the fine level always has the new Jacobian",
        minimum=1)
    grid_sequence: int = _option(
        1, "grid sequencing: solve on the lattices of spacing 2^N h, ..., 2h first, each "
        "starting the next, N at least this (0: off)", minimum=0)
    grid_sequence_nodes: int = _option(
        25000, "grid sequencing goes on to coarser lattices, beyond -fcm_grid_sequence, while "
        "the coarsest has more than this many nodes (0: exactly -fcm_grid_sequence)",
        minimum=0)
    grid_sequence_max_spacing: float = _option(
        2.0, "grid sequencing goes on beyond -fcm_grid_sequence (-fcm_grid_sequence_nodes) "
        "only to lattices of at most this spacing (in λ)", minimum=0.0, open_minimum=True)
    continuation_first_step: float = _option(
        0.1, "first load fraction tried when Newton fails at the full load",
        minimum=0.0, maximum=1.0, open_minimum=True)
    continuation_min_step: float = _option(
        1e-4, "give up the load continuation when its increment falls below this",
        minimum=0.0, maximum=1.0, open_minimum=True)
    grid_sequence_min_step: float = _option(
        0.01, "give up a grid-sequencing solve's load continuation when its increment falls "
        "below this, instead of -fcm_continuation_min_step",
        minimum=0.0, maximum=1.0, open_minimum=True)
    continuation_resume: int = _option(
        1, "a failed load continuation hands its path on: the finer lattice after a "
        "grid-sequencing solve, and the positive scheme's limited solve after the "
        "trapezoidal rule's, continue it from its last converged state short of where it "
        "ended (0: they start from the background)", choices=(0, 1))
    continuation_secant: int = _option(
        1, "a load continuation that continues a failed solve's loading path starts each "
        "Newton solve on the line through the path's last two converged states (0: at the "
        "last one, as a continuation from the background does)", choices=(0, 1))
    continuation_steps: int = _option(
        60, "most Newton solves in a load continuation (0: no continuation)", minimum=0)
    continuation_newton_steps: int = _option(
        20, "most Newton steps of one load-continuation solve", minimum=1)
    ksp_finish: int = _option(
        1, "end the linear solve of a Newton step predicted (quadratically) to come near the "
        "solve's target (stagnation.FINISH_PREDICTED) at the residual that ends it, and keep "
        "the coarse operators at such a step late in the solve (0: the Eisenstat-Walker "
        "tolerance alone; multigrid only)", choices=(0, 1))
    ksp_stagnation_its: int = _option(
        25, "stop a linear solve (as failed) whose residual did not halve in the last this "
        "many iterations (0: off, PETSc's tolerances and -ksp_max_it alone)", minimum=0)
    direct_fallback: int = _option(
        1, "MUMPS LU where the multigrid cannot solve: from the start where the background "
        "does not absorb (the zero background), else once a linear solve failed (0: off)",
        choices=(0, 1))

    options_prefix: str = ""
    grid_sequencing: bool = False
    #: the solve's options are its own: the defaults and its scene's go under its prefix,
    #: the command line's unprefixed ones do not reach it (a prediction made for a user's run)
    private: bool = False
    given: Mapping[str, str] = field(default_factory=dict, compare=False)

    @classmethod
    def resolve(cls, scene_options: Mapping[str, str] | None = None) -> "SolverConfig":
        """The configuration in force: each option from PETSc's options database (the command
        line), else from ``scene_options`` (a scene's ``[solver]`` table), else its default.
        Raises :class:`~fcm_petsc.errors.OptionError` naming a bad value."""
        from petsc4py import PETSc
        db, scene_options = PETSc.Options(), scene_options or {}
        values, given = {}, {}
        for name, option in FCM_OPTIONS.items():
            if db.hasName(name):
                text, where = db.getString(name, ""), "option"
            elif name in scene_options:
                text, where = scene_options[name], "[solver]"
            else:
                continue
            try:
                values[name[len(_PREFIX):]] = option.parse(text)
            except ValueError as exc:
                shown = text.strip() or "(no value)"
                raise OptionError(f"{where} -{name} {shown}: {exc}" if where == "option"
                                  else f"[solver] {name} = {shown}: {exc}") from None
            given[name] = text
        return cls(**values, given=given)

    def for_grid_sequencing(self) -> "SolverConfig":
        """The configuration of a grid-sequencing solve: its options under
        :data:`COARSE_PREFIX`, its own load-continuation floor."""
        return dataclasses.replace(self, options_prefix=COARSE_PREFIX, grid_sequencing=True)

    @property
    def continuation_floor(self) -> float:
        """The smallest load increment this solve's continuation tries."""
        return self.grid_sequence_min_step if self.grid_sequencing else self.continuation_min_step


_PREFIX = "fcm_"
_KINDS = {"int": int, "float": float}

#: fcm-petsc's own options, by name (``fcm_`` + a field of :class:`SolverConfig`).  They apply
#: to the grid-sequencing solves too.
FCM_OPTIONS: dict[str, FcmOption] = {
    _PREFIX + f.name: FcmOption(_PREFIX + f.name, _KINDS[f.type], f.default, **f.metadata)
    for f in dataclasses.fields(SolverConfig) if "help" in f.metadata}
