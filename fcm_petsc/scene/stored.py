"""A scene read back from an output file, as it was solved, without today's checks.

An output file stores its scene as TOML with every default filled in (`Scene.to_toml`).  Its
readers must not apply the rules of :mod:`.reading`: a later, stricter version would make old
files unreadable, and a later version's new keys would make a file unreadable by an older
reader.  :func:`stored_scene` therefore takes each key it knows at its stored value (the
schema's default where absent), ignores keys it does not know, and checks only that a value
the readers use has the type they need.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..physics import model as fcm_model
from .schema import AUTO, Domain, Load, Model, MonteCarlo, Numerics, Output, Scene


class StoredSceneError(ValueError):
    """A stored scene lacks a value the readers need, or holds one of the wrong type."""


def stored_scene(table: dict[str, Any], background: np.ndarray | None = None,
                 source: str = "scene attribute") -> Scene:
    """The :class:`~.schema.Scene` of a stored scene's TOML ``table``.  ``background``: the
    densities the file records (used where the stored spec is one this version does not
    know how to evaluate)."""
    domain_t, model_t = _table(table, "domain"), _table(table, "model")
    defaults = Domain(1.0, 1.0, 1.0)
    domain = Domain(*(_number(domain_t, "domain", key) for key in ("width", "depth", "spacing")),
                    **{key: _text(domain_t, "domain", key, getattr(defaults, key))
                       for key in ("lateral", "surface", "bottom", "boundary")})
    effects = model_t.get("effects", list(Model().effects))
    if not isinstance(effects, list) or not all(isinstance(e, str) for e in effects):
        raise StoredSceneError(f"{source}: model.effects is not an array of strings")
    merge_weight = _number(model_t, "model", "merge_weight", Model().merge_weight)
    spec = model_t.get("background", "isotropic" if "merging" in effects else "zero")
    densities = _densities(spec, merge_weight)
    if densities is None:
        if background is None:
            raise StoredSceneError(f"{source}: model.background {spec!r} is not one this "
                                   "version knows, and no densities were given")
        densities = np.asarray(background, dtype=float)
    model = Model(tuple(effects), merge_weight, bool(model_t.get("linearize", False)),
                  tuple(float(p) for p in densities), spec,
                  _text(model_t, "model", "equations", Model().equations))
    loads = table.get("loads", [])
    if not isinstance(loads, list):
        raise StoredSceneError(f"{source}: loads is not an array of tables")
    loads = tuple(Load(*(_number(_table({"load": load}, "load"), f"load {i}", key)
                         for key in ("x", "force", "angle", "width")))
                  for i, load in enumerate(loads, start=1))
    solver = _table(table, "solver")
    output = _table(table, "output").get("file")
    return Scene(domain, model, loads,
                 Numerics(_text(_table(table, "numerics"), "numerics", "scheme",
                                Numerics().scheme)),
                 {str(k): str(v) for k, v in solver.items()},
                 Output(output if isinstance(output, str) else None),
                 monte_carlo=_monte_carlo(table.get("monte_carlo")), source=source)


def _monte_carlo(table: Any) -> MonteCarlo | None:
    """A stored ``[monte_carlo]`` table (fcm-mc's), None when absent; keys it does not know
    are ignored, ``omega`` must be a number."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise StoredSceneError("monte_carlo is not a table")
    defaults = MonteCarlo(1.0)
    omega = _number(table, "monte_carlo", "omega")

    def integer(key: str) -> int | str:
        value = table.get(key, getattr(defaults, key))
        return value if isinstance(value, (int, str)) and not isinstance(value, bool) \
            else getattr(defaults, key)
    target = table.get("standard_error")
    planes = table.get("planes", [])
    return MonteCarlo(omega, integer("realisations"),
                      float(target) if isinstance(target, (int, float)) else None,
                      integer("seed"),
                      tuple(float(p) for p in planes if isinstance(p, (int, float)))
                      if isinstance(planes, list) else (),
                      integer("steps") if table.get("steps") != AUTO else AUTO,
                      integer("burn_in") if table.get("burn_in") != AUTO else AUTO,
                      integer("batches"))


def _table(table: dict[str, Any], key: str) -> dict[str, Any]:
    value = table.get(key, {})
    if not isinstance(value, dict):
        raise StoredSceneError(f"{key} is not a table")
    return value


def _number(table: dict[str, Any], where: str, key: str, default: float | None = None) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StoredSceneError(f"{where}.{key} is {'missing' if value is None else 'not a number'}")
    return float(value)


def _text(table: dict[str, Any], where: str, key: str, default: str) -> str:
    value = table.get(key, default)
    if not isinstance(value, str):
        raise StoredSceneError(f"{where}.{key} is not a string")
    return value


def _densities(spec: Any, merge_weight: float) -> np.ndarray | None:
    """The six densities of a background spec, None for a spec this version does not know."""
    if spec == "isotropic":
        return fcm_model.isotropic_background(merge_weight)
    if spec == "zero":
        return np.zeros(fcm_model.NDIR)
    if isinstance(spec, dict) and spec.get("family") in ("A", "B") and \
            isinstance(spec.get("q"), (int, float)) and spec["q"] > 0:
        return fcm_model.family_background(spec["family"], float(spec["q"]))
    if isinstance(spec, list) and len(spec) == fcm_model.NDIR and \
            all(isinstance(p, (int, float)) and not isinstance(p, bool) for p in spec):
        return np.asarray(spec, dtype=float)
    return None
