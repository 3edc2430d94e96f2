"""Scene files: reading, defaults, validation messages, round trips through to_toml, fuzzing."""
from __future__ import annotations

import copy
import dataclasses
import math
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from fcm_petsc.physics import model
from fcm_petsc import scene
from fcm_petsc.chains.numerics import SURFACES
from fcm_petsc.chains.geometry import lattice_shape
from fcm_petsc.chains.problem import Problem
from fcm_petsc.scene import (SceneError, estimate_memory_bytes, load_scene, parse_scene,
                             scene_from_dict)

EXAMPLE = """
[domain]
width = 60.0
depth = 30.0
spacing = 0.25
lateral = "open"
surface = "traction"

[model]
effects = ["splitting", "merging"]
merge_weight = 1.0
linearize = false
background = "isotropic"

[[loads]]
x = 30.0
force = 1.0
angle = 90.0
width = 1.0

[numerics]
scheme = "second-order"

[solver]
snes_rtol = 1e-10

[output]
file = "normal.h5"
"""
MINIMAL = "[domain]\nwidth = 10\ndepth = 5\nspacing = 0.5\n"
ROUND_TRIP = {
    "example": EXAMPLE,
    "minimal": MINIMAL,
    "splitting only": MINIMAL + '[model]\neffects = ["splitting"]\nmerge_weight = 0.5\n',
    "periodic inflow family B": """
        [domain]
        width = 8
        depth = 4
        spacing = 0.25
        lateral = "periodic"
        surface = "inflow"
        [model]
        effects = ["merging", "splitting"]
        linearize = true
        background = {q = 1.5, family = "B"}
        [[loads]]
        x = 0
        force = 0
        angle = 60
        width = 0
        [[loads]]
        x = 7.75
        force = 2.5e3
        angle = 120
        width = 0.3
        """,
    "explicit background, odd strings": MINIMAL + """
        [model]
        merge_weight = 0.25
        background = [4, 4, 4, 4, 4, 4.0]
        [solver]
        snes_monitor = true
        snes_converged_reason = false
        ksp = {type = "gmres", gmres = {restart = 30}}
        pc_type = "mg"
        snes_atol = 1e-300
        [output]
        file = "dir with \\"quotes\\"/a\\u0001b\\tc\\u2028d é.h5"
        """,
}


def _read(text: str) -> scene.Scene:
    return parse_scene(text, "normal.toml")


def test_example_reads_as_written():
    s = _read(EXAMPLE)
    assert s.domain == scene.Domain(60.0, 30.0, 0.25, "open", "traction")
    assert s.model.effects == ("splitting", "merging") and s.model.merging
    assert s.model.background == (1.0,) * 6 and s.model.background_spec == "isotropic"
    assert s.loads == (scene.Load(x=30.0, force=1.0, angle=90.0, width=1.0),)
    assert s.numerics.scheme == "second-order"
    assert s.solver == {"snes_rtol": "1e-10"}
    assert s.output.file == "normal.h5" and s.source == "normal.toml"


def test_defaults_are_filled_in():
    s = _read(MINIMAL)
    assert (s.domain.lateral, s.domain.surface) == ("open", "traction")
    assert s.model == scene.Model(("splitting", "merging"), 1.0, False, (1.0,) * 6, "isotropic")
    assert (s.loads, s.numerics.scheme, s.solver, s.output.file) == ((), "positive", {}, None)
    written = tomllib.loads(s.to_toml())
    assert set(written["domain"]) == {"width", "depth", "spacing", "lateral", "surface", "bottom",
                                      "boundary"}
    assert s.domain.bottom == "open"
    assert set(written["model"]) == {"equations", "effects", "merge_weight", "linearize",
                                     "background"}
    assert s.model.equations == "chains"


def test_background_default_follows_merging():
    no_merging = _read(MINIMAL + '[model]\neffects = ["splitting"]\n').model
    assert (no_merging.background_spec, no_merging.background) == ("zero", (0.0,) * 6)
    assert not no_merging.merging
    half = _read(MINIMAL + "[model]\nmerge_weight = 0.5\n").model
    assert half.background == (2.0,) * 6  # q = 1/φ0


def test_load_angle_defaults_to_normal():
    s = _read(MINIMAL + "[[loads]]\nx = 5\nforce = 1\nwidth = 0\n")
    assert s.loads[0].angle == 90.0


@pytest.mark.parametrize("text", ROUND_TRIP.values(), ids=ROUND_TRIP.keys())
def test_to_toml_round_trips(text):
    s = _read(text)
    again = parse_scene(s.to_toml(), "written.toml")
    assert again == s
    for line in s.to_toml().splitlines():  # one line per entry, whatever the strings hold
        assert not line or line.startswith(("#", "[")) or " = " in line
    assert again.to_toml().splitlines()[1:] == s.to_toml().splitlines()[1:]  # line 0 names source


def test_normalisation():
    s = _read(ROUND_TRIP["periodic inflow family B"])
    assert s.model.effects == ("splitting", "merging")  # canonical order
    assert s.model.background_spec == {"family": "B", "q": 1.5}
    assert s.model.background == tuple(model.family_background("B", 1.5))
    assert all(isinstance(v, float) for v in dataclasses.astuple(s.loads[0]))


def test_solver_table_becomes_petsc_strings():
    s = _read(ROUND_TRIP["explicit background, odd strings"])
    assert s.solver == {"snes_monitor": "", "snes_converged_reason": "false", "ksp_type": "gmres",
                        "ksp_gmres_restart": "30", "pc_type": "mg", "snes_atol": "1e-300"}


def test_replace_and_frozen():
    s = _read(EXAMPLE)
    coarse = dataclasses.replace(s, domain=dataclasses.replace(s.domain, spacing=0.5))
    assert coarse.domain.spacing == 0.5 and s.domain.spacing == 0.25
    assert _read(coarse.to_toml()) == coarse
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.domain.width = 1.0


@pytest.mark.parametrize("lateral", ["open", "periodic"])
def test_shape_unknowns_and_memory(lateral):
    s = _read(EXAMPLE.replace('"open"', f'"{lateral}"'))
    nz, nx = lattice_shape(60.0, 30.0, 0.25, lateral == "periodic")
    assert s.domain.shape == (nz, nx) and nx == (241 if lateral == "open" else 240)
    assert s.domain.unknowns == 6 * nz * nx
    assert estimate_memory_bytes(s) == nz * nx * scene.BYTES_PER_NODE


def test_anisotropic_families_accepted_with_merging_at_unit_weight():
    for family in ("A", "B"):
        s = _read(MINIMAL + f'[model]\nbackground = {{family = "{family}", q = 3}}\n')
        assert s.model.background == tuple(model.family_background(family, 3.0))
    explicit = [float(p) for p in model.family_background("A", 2.0)]
    assert _read(MINIMAL + f"[model]\nbackground = {explicit}\n").model.background_spec == explicit


PERIODIC = "[domain]\nwidth = 40\ndepth = 20\nspacing = 0.5\nlateral = \"periodic\"\n"
ONE_LOAD = "[[loads]]\nx = 20.0\nforce = 1.0\nwidth = 1.0\n"


def test_a_loaded_periodic_traction_slab_gets_the_mean_load_boundary():
    s = _read(PERIODIC + ONE_LOAD)
    assert s.domain.boundary == "mean-load"
    assert parse_scene(s.to_toml()) == s
    # the uniform state carrying σ_zz,bg + F/W = 3 + 1/40: family B with a + 1/a = 2 + 1/60
    P = Problem.from_scene(s).inflow_state
    a = P[1]
    assert a < 1 and a + 1 / a == pytest.approx(2 + 1 / 60, rel=1e-14)
    np.testing.assert_allclose(P, [1, a, a, 1, 1 / a, 1 / a], rtol=1e-13)
    # no load, open sides, the inflow surface or the linearised model: the background's
    for text in (PERIODIC, MINIMAL + ONE_LOAD.replace("20.0", "5.0"),
                 PERIODIC + 'surface = "inflow"\n' + ONE_LOAD,
                 PERIODIC + "[model]\nlinearize = true\n" + ONE_LOAD):
        assert _read(text).domain.boundary == "background"


@pytest.mark.parametrize("text, message", [
    (PERIODIC + 'surface = "inflow"\nboundary = "mean-load"\n', "needs the traction surface"),
    (PERIODIC + 'boundary = "mean-load"\n[model]\nlinearize = true\n' + ONE_LOAD,
     "needs the nonlinear model"),
    (PERIODIC + '[model]\nbackground = "zero"\n' + ONE_LOAD,
     r"\(the default on a loaded periodic slab\) no non-negative uniform state"),
])
def test_mean_load_boundary_is_refused_where_it_cannot_be(text, message):
    with pytest.raises(SceneError, match=message):
        _read(text)


@pytest.mark.parametrize("name", ["second-order", "first-order", "positive"])
def test_every_scheme_is_accepted(name):
    assert _read(MINIMAL + f'[numerics]\nscheme = "{name}"\n').numerics.scheme == name


def test_unknown_scheme_is_refused_with_the_choices():
    with pytest.raises(SceneError, match="one of"):
        _read(MINIMAL + '[numerics]\nscheme = "third-order"\n')


DELETE = object()
BASE = tomllib.loads(EXAMPLE)


def _changed(changes: dict) -> dict:
    """``BASE`` with ``{path: value}`` applied; a path is a tuple of keys, DELETE removes it."""
    d = copy.deepcopy(BASE)
    for path, value in changes.items():
        parent = d
        for key in path[:-1]:
            parent = parent[key] if isinstance(parent, list) else parent.setdefault(key, {})
        if value is DELETE:
            del parent[path[-1]]
        else:
            parent[path[-1]] = value
    return d


LOAD = ("loads", 0)
FAILURES = [
    ({("domain", "width"): -1.0}, ["[domain] width = -1.0", "must be > 0"]),
    ({("domain", "depth"): 0}, ["[domain] depth = 0", "must be > 0"]),
    ({("domain", "spacing"): -1.0}, ["[domain] spacing = -1.0: must be > 0"]),
    ({("domain", "spacing"): 5e-324, ("domain", "width"): 1e308}, ["spacing", "overflows"]),
    ({("domain", "spacing"): DELETE}, ["[domain] spacing: required key missing"]),
    ({("domain",): DELETE}, ["[domain] width: required key missing"]),
    ({("domain", "spacing"): 50.0}, ["[domain] spacing = 50.0",
                                     "spacing 50.0 is larger than the domain allows", "3 x 3",
                                     "at most about 23.1"]),  # 30/(1.5·√3/2): depth limits
    ({("domain", "width"): 1.0, ("domain", "spacing"): 1.0},
     ["spacing 1.0 is larger", "at most about 0.667"]),  # 1/1.5: round(1.5) = 2, + 1 columns
    ({("domain", "width"): 0.8, ("domain", "lateral"): "periodic"},
     ["spacing 0.25 is larger than the domain allows", "3 x 4", "periodic",
      "at most about 0.229"]),  # 0.8/3.5: round(3.5) = 4 columns
    ({("domain", "width"): True}, ["[domain] width = true", "finite number", "boolean"]),
    ({("domain", "width"): "60"}, ["[domain] width = \"60\"", "string"]),
    ({("domain", "width"): math.nan}, ["[domain] width = nan", "finite"]),
    ({("domain", "depth"): -math.inf}, ["[domain] depth = -inf", "finite"]),
    ({("domain", "depth"): 10**400}, ["[domain] depth = <", "finite"]),
    ({("domain", "lateral"): "closed"}, ["[domain] lateral = \"closed\"",
                                          '"open", "periodic", "wall"']),
    ({("domain", "surface"): 1}, ["[domain] surface = 1", "must be a string"]),
    ({("domain", "widht"): 1.0}, ["[domain] widht: unknown key (did you mean width?)"]),
    ({("domain", "a\nb"): 1.0}, ["[domain] \"a\\nb\": unknown key"]),
    ({("model", "effects"): []}, ["[model] effects = []", '"splitting" is required']),
    ({("model", "effects"): ["merging"]}, ["[model] effects", '"splitting" is required']),
    ({("model", "effects"): ["splitting", "splitting"]}, ["[model] effects", "twice"]),
    ({("model", "effects"): ["splitting", "friction"]}, ["[model] effects", '"friction"']),
    ({("model", "effects"): "splitting"}, ["[model] effects", "array of strings"]),
    ({("model", "effects"): ["splitting", 2]}, ["[model] effects", "integer"]),
    ({("model", "merge_weight"): 0}, ["[model] merge_weight = 0", "(0, 1]"]),
    ({("model", "merge_weight"): 1.5}, ["[model] merge_weight = 1.5", "(0, 1]"]),
    ({("model", "linearize"): "yes"}, ["[model] linearize = \"yes\"", "true or false"]),
    ({("model", "effects"): ["splitting"]}, ["[model] background = \"isotropic\"", "merging"]),
    ({("model", "background"): "isotropc"}, ["[model] background = \"isotropc\"",
                                           '(did you mean "isotropic"?)']),
    ({("model", "background"): 3}, ["[model] background = 3", "integer"]),
    ({("model", "merge_weight"): 1e-160}, ["[model] background = \"isotropic\"", "too large"]),
    ({("model", "background"): {"family": "A", "q": 2}, ("model", "merge_weight"): 0.5},
     ["[model] background = {family = \"A\", q = 2.0}", "max |S_k(P)| = "]),
    ({("model", "background"): {"family": "B", "q": 2}, ("model", "effects"): ["splitting"]},
     ["[model] background", "max |S_k(P)| = "]),
    ({("model", "background"): {"family": "A", "q": -1}}, ["[model.background] q = -1", "> 0"]),
    ({("model", "background"): {"family": "A", "q": 0}}, ["[model.background] q = 0", "> 0"]),
    ({("model", "background"): {"family": "A", "q": 1e-200}}, ["[model] background", "non-finite"]),
    ({("model", "background"): {"family": "C", "q": 1}}, ["[model.background] family = \"C\""]),
    ({("model", "background"): {"family": "A"}}, ["[model.background] q: required key missing"]),
    ({("model", "background"): {"family": "A", "q": 1, "r": 1}}, ["[model.background] r: unknown"]),
    ({("model", "background"): [1.0] * 5}, ["[model] background = [1.0, 1.0", "6 finite non-neg"]),
    ({("model", "background"): [1.0] * 5 + [-1.0]}, ["[model] background", "non-negative"]),
    ({("model", "background"): [1.0] * 5 + [math.nan]}, ["[model] background", "finite"]),
    ({("model", "background"): [1.0] * 5 + [2.0]}, ["[model] background", "max |S_k(P)| = 3"]),
    ({LOAD + ("x",): 70.0}, ["[[loads]] #1 x = 70.0", "load off the surface", "[0, 60.0]"]),
    ({LOAD + ("x",): -0.1}, ["[[loads]] #1 x = -0.1", "load off the surface"]),
    ({LOAD + ("x",): 60.0, ("domain", "lateral"): "periodic"},
     ["[[loads]] #1 x = 60.0", "load off the surface", "[0, 60.0)"]),
    ({LOAD + ("force",): -1.0}, ["[[loads]] #1 force = -1.0", ">= 0"]),
    ({LOAD + ("force",): math.inf}, ["[[loads]] #1 force = inf", "finite"]),
    ({LOAD + ("angle",): 59.9}, ["[[loads]] #1 angle = 59.9", "[60, 120]"]),
    ({LOAD + ("angle",): 120.1}, ["[[loads]] #1 angle = 120.1", "[60, 120]"]),
    ({LOAD + ("width",): -0.5}, ["[[loads]] #1 width = -0.5", ">= 0"]),
    ({LOAD + ("x",): DELETE}, ["[[loads]] #1 x: required key missing"]),
    ({LOAD + ("wdith",): 1.0}, ["[[loads]] #1 wdith: unknown key (did you mean width?)"]),
    ({("loads",): {"x": 1.0}}, ["[[loads]]: must be an array of tables"]),
    ({("loads",): [3]}, ["[[loads]] #1: must be a table"]),
    ({("solver", "-ksp_type"): "cg"}, ["[solver] -ksp_type", "leading \"-\""]),
    ({("solver", "ksp type"): "cg"}, ["[solver] \"ksp type\"", "letters, digits"]),
    ({("solver", "ksp_type"): ["cg"]}, ["[solver] ksp_type = [\"cg\"]", "string, number or"]),
    ({("solver", "ksp_rtol"): math.nan}, ["[solver] ksp_rtol = nan", "finite"]),
    ({("solver", "ksp_max_it"): 2**64}, ["[solver] ksp_max_it", "64 bits"]),
    ({("solver", "ksp_type"): "cg", ("solver", "ksp"): {"type": "gmres"}},
     ["[solver] ksp_type", "twice"]),
    ({("solver",): 3}, ["[solver]: must be a table"]),
    ({("output", "file"): ""}, ["[output] file = \"\"", "empty"]),
    ({("output", "file"): 3}, ["[output] file = 3", "string"]),
    ({("numerics", "scheme"): "upwind"}, ["[numerics] scheme = \"upwind\"", "one of"]),
    ({("numerics",): []}, ["[numerics]: must be a table"]),
    ({("domian",): {}}, ["[domian]: unknown table (did you mean [domain]?)"]),
    ({("load",): []}, ["[load]: unknown table (did you mean [[loads]]?)"]),
]


@pytest.mark.parametrize("changes, fragments", FAILURES, ids=[f[1][0] for f in FAILURES])
def test_bad_input_is_refused_naming_key(changes, fragments):
    with pytest.raises(SceneError) as info:
        scene_from_dict(_changed(changes), "normal.toml")
    message = str(info.value)
    assert len(message.splitlines()) == 1 and message.startswith("normal.toml: ")
    for fragment in fragments:
        assert fragment in message


def test_scene_must_be_a_table():
    with pytest.raises(SceneError, match="must be a table"):
        scene_from_dict([], "normal.toml")


@pytest.mark.parametrize("text", ["a = " + "[" * 5000, "a = " + "9" * 5000],
                         ids=["deep nesting", "huge integer"])
def test_toml_parser_limits_become_scene_errors(text):
    with pytest.raises(SceneError, match="normal.toml: malformed TOML: "):
        _read(text)


def test_message_is_one_line_whatever_the_source():
    with pytest.raises(SceneError) as info:
        parse_scene("[domain", "odd\nname\u2028.toml")
    assert str(info.value).startswith("odd\\x0aname\\u2028.toml: malformed TOML")
    assert len(str(info.value).splitlines()) == 1


def test_load_scene(tmp_path):
    path = tmp_path / "normal.toml"
    path.write_text(EXAMPLE)
    assert load_scene(path) == _read(EXAMPLE) and load_scene(path).source == str(path)
    path.write_text(EXAMPLE + "\n[solver\n")
    with pytest.raises(SceneError, match=r"normal\.toml: malformed TOML: .*line \d+"):
        load_scene(path)
    path.write_bytes(b"[domain]\nwidth = \xff\n")
    with pytest.raises(SceneError, match=r"normal\.toml: not UTF-8"):
        load_scene(path)
    with pytest.raises(SceneError, match=r"missing\.toml: cannot read"):
        load_scene(tmp_path / "missing.toml")


def _check_outcome(read) -> None:
    """``read()`` either gives a Scene that round-trips or raises a one-line SceneError."""
    try:
        s = read()
    except SceneError as e:
        assert len(str(e).splitlines()) == 1
        return
    assert isinstance(s, scene.Scene)
    assert parse_scene(s.to_toml()) == s


_NAMES = st.sampled_from(["width", "depth", "spacing", "lateral", "surface", "bottom", "effects",
                          "merge_weight", "linearize", "background", "family", "q", "x", "force",
                          "angle", "file", "scheme", "ksp", "domain", "model", "loads", "-pc"])
_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8),
    st.sampled_from([0, 1, 2.0, 30.0, 60.0, 0.25, "open", "periodic", "wall", "inflow", "isotropic",
                     "zero", "A", "B", "splitting", "merging", "second-order", [1.0] * 6]))
_VALUES = st.recursive(_SCALARS, lambda inner: st.one_of(
    st.lists(inner, max_size=7), st.dictionaries(st.one_of(_NAMES, st.text(max_size=5)), inner,
                                                 max_size=3)), max_leaves=8)
_FUZZ = settings(max_examples=300, deadline=None, database=None,  # no example files in the repo
                 suppress_health_check=[HealthCheck.too_slow])


def _mutate(data, d: dict) -> None:
    """Walk down ``d`` to a random table or array and delete, replace or add one entry there."""
    node = d
    while True:
        inner = [k for k, v in _items(node) if isinstance(v, (dict, list))]
        if not inner or data.draw(st.booleans()):
            break
        node = node[data.draw(st.sampled_from(inner))]
    keys = [k for k, _ in _items(node)]
    operation = data.draw(st.sampled_from(["delete", "set", "add"]))
    if operation == "add" or not keys:
        value = data.draw(_VALUES)
        if isinstance(node, dict):
            node[data.draw(st.one_of(_NAMES, st.text(max_size=5)))] = value
        else:
            node.append(value)
        return
    key = data.draw(st.sampled_from(keys))
    if operation == "delete":
        del node[key]
    else:
        node[key] = data.draw(_VALUES)


def _items(node):
    """(key, value) pairs of a table or an array."""
    return node.items() if isinstance(node, dict) else enumerate(node)


@_FUZZ
@given(st.data())
def test_fuzz_dict_mutations_raise_only_scene_errors(data):
    d = tomllib.loads(ROUND_TRIP["periodic inflow family B"])
    for _ in range(data.draw(st.integers(1, 4))):
        _mutate(data, d)
    _check_outcome(lambda: scene_from_dict(d, "fuzz"))


@st.composite
def _valid_scene_dicts(draw) -> dict:
    """Scene dicts that satisfy every rule, with values spread over their allowed ranges."""
    lateral = draw(st.sampled_from(scene.LATERAL))
    bottom = draw(st.sampled_from(scene.BOTTOMS))
    surface = draw(st.sampled_from(SURFACES))
    if lateral == "periodic" and bottom == "wall":
        surface = "inflow"                        # with traction that box is singular
    spacing = draw(st.floats(1e-3, 0.25))
    width = draw(st.floats(1.0, 1e3))
    if lateral == "wall":                         # walls stand on lattice nodes
        width = spacing * round(width / spacing)
    effects = draw(st.sampled_from([["splitting"], ["splitting", "merging"],
                                    ["merging", "splitting"]]))
    merging = "merging" in effects
    merge_weight = draw(st.just(1.0) | st.floats(1e-3, 1.0))
    backgrounds = [st.just("zero"), st.just([0.0] * 6)]
    if merging:
        backgrounds += [st.just("isotropic"), st.just([1 / merge_weight] * 6)]
    if merging and merge_weight == 1.0:
        # walls reflect only mirror-symmetric states: family B at side walls, q = 1 at a bottom
        families = "B" if lateral == "wall" else "AB"
        q = st.just(1.0) if bottom == "wall" else st.floats(0.01, 100.0)
        backgrounds.append(st.fixed_dictionaries({"family": st.sampled_from(families), "q": q}))
    load = st.fixed_dictionaries({
        "x": st.floats(0.0, width, exclude_max=lateral == "periodic"),
        "force": st.floats(0.0, 1e6), "angle": st.floats(60.0, 120.0),
        "width": st.floats(0.0, 10.0)})
    option = st.one_of(st.text(), st.booleans(), st.integers(-2**63, 2**63 - 1),
                       st.floats(allow_nan=False, allow_infinity=False))
    return {
        "domain": {"width": width, "depth": draw(st.floats(1.0, 1e3)), "spacing": spacing,
                   "lateral": lateral, "surface": surface, "bottom": bottom,
                   # (always allowed; "mean-load", the default on loaded periodic slabs, is
                   # refused where no uniform state carries the mean load: tested apart)
                   "boundary": "background"},
        "model": {"effects": effects, "merge_weight": merge_weight,
                  "linearize": draw(st.booleans()), "background": draw(st.one_of(backgrounds))},
        "loads": draw(st.lists(load, max_size=3)),
        "solver": draw(st.dictionaries(st.from_regex(r"[a-z_]{1,12}", fullmatch=True), option,
                                       max_size=4)),
        "output": draw(st.fixed_dictionaries({}, optional={"file": st.text(min_size=1)})),
    }


@_FUZZ
@given(_valid_scene_dicts())
def test_valid_scenes_are_read_and_round_trip(d):
    s = scene_from_dict(d, "generated")
    assert s.domain.width == d["domain"]["width"] and len(s.loads) == len(d["loads"])
    assert s.output.file == d["output"].get("file") and set(s.solver) == set(d["solver"])
    assert parse_scene(s.to_toml()) == s


@_FUZZ
@given(st.text(max_size=200))
def test_fuzz_random_text_raises_only_scene_errors(text):
    _check_outcome(lambda: parse_scene(text, "fuzz"))


@_FUZZ
@given(st.sampled_from(list(ROUND_TRIP.values())), st.integers(0, 10**6), st.integers(0, 8),
       st.text(max_size=12))
def test_fuzz_spliced_scene_text_raises_only_scene_errors(text, at, cut, insert):
    at %= len(text) + 1
    _check_outcome(lambda: parse_scene(text[:at] + insert + text[at + cut:], "fuzz"))
