"""Scene files: one numerical experiment as TOML, read into frozen dataclasses and checked;
the domain rule and the memory estimate that size a scene.

The public API is re-exported here: ``from fcm_petsc.scene import load_scene, Scene``.
"""
from .reading import (BOTTOMS, BOUNDARIES, EFFECTS, LATERAL, BYTES_PER_NODE, Domain, Load,
                      Model, Numerics, Output, Scene, SceneError, estimate_memory_bytes,
                      load_scene, parse_scene, scene_from_dict)

__all__ = ["BOTTOMS", "BOUNDARIES", "EFFECTS", "LATERAL", "BYTES_PER_NODE", "Domain", "Load",
           "Model", "Numerics", "Output", "Scene", "SceneError", "estimate_memory_bytes",
           "load_scene", "parse_scene", "scene_from_dict"]
