"""Scene files: one numerical experiment as TOML, read into frozen dataclasses and checked
(:mod:`.schema`, :mod:`.reading`), or read back from an output file without today's checks
(:mod:`.stored`); what a scene costs (:mod:`.cost`) and how large a box a response needs
(:mod:`.domain_rule`).

The public API is re-exported here: ``from fcm_petsc.scene import load_scene, Scene``.
"""
from ..errors import SceneError
from .cost import BYTES_PER_NODE, estimate_memory_bytes
from .reading import load_scene, parse_scene, scene_from_dict
from .schema import (BOTTOMS, BOUNDARIES, EFFECTS, LATERAL, Domain, Load, Model, MonteCarlo,
                     Numerics, Output, Scene)

__all__ = ["BOTTOMS", "BOUNDARIES", "EFFECTS", "LATERAL", "BYTES_PER_NODE", "Domain", "Load",
           "Model", "MonteCarlo", "Numerics", "Output", "Scene", "SceneError", "estimate_memory_bytes",
           "load_scene", "parse_scene", "scene_from_dict"]
