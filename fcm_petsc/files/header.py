"""Checking an output file and reading what it says about itself (its header).

:func:`check` refuses a file that is not a complete output of a known schema version with
every required attribute and dataset in its shape (:class:`~.layout.LayoutError`), reading
attributes and shapes only; its stored scene is read without today's scene checks.  The
layout itself is :mod:`.layout`'s.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..physics import model
from ..scene import Scene
from ..scene.stored import StoredSceneError, stored_scene
from .layout import (COMPLETE, DATASETS, KNOWN_VERSIONS, ROOT, SOLVER, SOLVER_ATTRIBUTES,
                     STORED_SCENE_KEYS, LayoutError, plain)

if TYPE_CHECKING:
    import h5py


@dataclass(frozen=True)
class Header:
    """What a checked file says about itself: lattice ``nz`` x ``nx`` of spacing ``spacing``
    (λ), its stored scene parsed (``scene``) and as a TOML table (``scene_table``)."""
    nz: int
    nx: int
    spacing: float
    scene: Scene
    scene_table: dict[str, Any]


def check(f: h5py.File) -> Header:
    """Check that ``f`` is a complete output of a known schema version with every required
    attribute and dataset, in its shape; raise `LayoutError` otherwise.

    Reads attributes and dataset shapes only, never the fields.
    """
    import h5py
    attrs = f.attrs
    complete = attrs.get(COMPLETE)
    if not (isinstance(complete, (bool, np.bool_)) and complete):
        state = "missing" if complete is None else f"{complete!r}"
        raise LayoutError(f"incomplete: root attribute '{COMPLETE}' is {state}, not true "
                          f"(run interrupted or still writing?)")
    version = attrs.get("schema_version")
    if not isinstance(version, (int, np.integer)) or int(version) not in KNOWN_VERSIONS:
        raise LayoutError(f"unknown schema_version {version!r} "
                          f"(this reader knows {KNOWN_VERSIONS})")
    _require("root attribute", [e.name for e in ROOT if e.required and e.name not in attrs])
    _require("dataset", [e.name for e in DATASETS if e.required
                         and not isinstance(f.get(e.name), h5py.Dataset)])
    solver = f[SOLVER].attrs
    _require("solver attribute", [e.name for e in SOLVER_ATTRIBUTES
                                  if e.required and e.name not in solver])

    nz, nx, spacing = int(attrs["nz"]), int(attrs["nx"]), float(attrs["spacing"])
    if nz < 2 or nx < 2 or not spacing > 0:
        raise LayoutError(f"lattice too small or spacing not positive (nz={nz}, nx={nx}, "
                          f"spacing={spacing})")
    for e in DATASETS:
        shape = e.expected_shape(nz, nx)
        if shape is not None and e.name in f and f[e.name].shape != shape:
            raise LayoutError(f"dataset {e.name} has shape {f[e.name].shape}, expected {shape}")
    background = np.asarray(attrs["background"], dtype=float)
    directions = np.asarray(attrs["directions"], dtype=float)
    if background.shape != (model.NDIR,) or directions.shape != (model.NDIR, 2):
        raise LayoutError(f"background shape {background.shape} / directions shape "
                          f"{directions.shape}, expected (6,) / (6, 2)")
    if not np.allclose(directions, model.DIRECTIONS, atol=1e-12):
        raise LayoutError("directions differ from the model's n_k = (cos θ_k, -sin θ_k)")
    scene, table = read_scene(plain(attrs["scene"]), background)
    return Header(nz, nx, spacing, scene, table)


def _require(what: str, missing: list[str]) -> None:
    if missing:
        raise LayoutError(f"missing {what}(s) {', '.join(missing)}")


def read_scene(text: str, background: np.ndarray | None = None
               ) -> tuple[Scene, dict[str, Any]]:
    """The stored scene ``text`` as a :class:`~fcm_petsc.scene.Scene`, read without today's
    checks (:mod:`fcm_petsc.scene.stored`), and as a TOML table; `LayoutError` when it is not
    valid TOML or lacks one of `STORED_SCENE_KEYS` (or a value the readers use)."""
    if not isinstance(text, str):
        raise LayoutError(f"scene attribute is {type(text).__name__}, not TOML text")
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LayoutError(f"scene attribute is not valid TOML ({exc})") from None
    domain = table.get("domain", {})
    absent = [key for key in STORED_SCENE_KEYS["domain"] if key not in domain]
    if absent:
        raise LayoutError("scene lacks " + ", ".join(f"domain.{key}" for key in absent))
    for number, load in enumerate(table.get("loads", []), start=1):
        absent = [key for key in STORED_SCENE_KEYS["loads"]
                  if not isinstance(load.get(key), (int, float))]
        if absent:
            raise LayoutError(f"scene load {number} lacks numeric {', '.join(absent)}")
    try:
        return stored_scene(table, background), table
    except StoredSceneError as exc:
        raise LayoutError(str(exc)) from None
