"""The documentation: README.md and docs/**/*.md link to files that exist, every page is
reachable from the README, they name only options and scene keys the code knows, the guide
carries no lab notebook (dates, issue numbers, commits: those belong to docs/measurements/ and
the README's cost table), and the repository points at nothing outside itself.  The commands
the pages give are run or checked by tests/test_docs_commands.py."""
from __future__ import annotations

import re
import subprocess
import tomllib
from pathlib import Path

import pytest

from fcm_petsc.largescale.predict import PREFIX as PREDICT_PREFIX

from fcm_petsc.solve.options import COARSE_PREFIX, FCM_OPTIONS
from fcm_petsc.scene import SceneError, parse_scene, scene_from_dict

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").rglob("*.md"))]
MEASUREMENTS = ROOT / "docs" / "measurements"
#: The README is the front door; the details live in docs/.  (CI's hook greps it for these.)
README_MAX_LINES = 200
README_COMMANDS = ("make run", "make test")

_FENCE = re.compile(r"^```.*?^```[ \t]*$", re.S | re.M)
_CODE_SPAN = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"!?\[[^\]\n]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")
_HEADING = re.compile(r"^#{1,6}[ \t]+(.+?)[ \t#]*$", re.M)
# `-fcm_mg_max_levels`, `fcm_grid_sequence = 0`; not the package `fcm_petsc`.
_FCM_OPTION = re.compile(r"(?<![\w.-])-?(fcm_[a-z0-9_]+)")


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _prose(text: str) -> str:
    """``text`` without fenced code blocks and code spans (links there are not links)."""
    return _CODE_SPAN.sub("", _FENCE.sub("", text))


def _anchors(path: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown file: lower case, punctuation dropped, spaces to
    hyphens, repeats numbered."""
    seen: dict[str, int] = {}
    anchors = set()
    for heading in _HEADING.findall(_FENCE.sub("", _text(path))):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def _relative_links(path: Path) -> list[str]:
    return [t for t in _LINK.findall(_prose(_text(path))) if not _SCHEME.match(t)]


def test_pages_exist_and_every_page_is_reachable_from_the_readme():
    names = {p.relative_to(ROOT).as_posix() for p in PAGES}
    assert {"README.md", "docs/index.md", "docs/tutorial.md", "docs/model.md", "docs/scenes.md",
            "docs/numerics.md", "docs/fcm-post.md", "docs/fcm-run.md",
            "docs/measurements/README.md"} <= names
    reached, todo = set(), [README.resolve()]
    while todo:
        page = todo.pop()
        if page in reached:
            continue
        reached.add(page)
        for target in _relative_links(page):
            dest = (page.parent / target.split("#")[0]).resolve()
            if dest.suffix == ".md" and dest.is_file():
                todo.append(dest)
    unreached = sorted(p.relative_to(ROOT).as_posix() for p in PAGES if p.resolve() not in reached)
    assert not unreached, f"pages no link from the README leads to: {unreached}"


def test_the_readme_leads_to_the_guide_index_and_the_tutorial():
    targets = {t.split("#")[0] for t in _relative_links(README)}
    assert {"docs/index.md", "docs/tutorial.md", "docs/fcm-post.md"} <= targets


# A date, an issue number, or a commit hash in backticks: the marks of a lab notebook.
_NOTEBOOK = re.compile(r"\b20\d\d-\d\d-\d\d\b|\bissue \d+|`[0-9a-f]{7}`")


@pytest.mark.parametrize("page", [p for p in PAGES if MEASUREMENTS not in p.parents],
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_the_guide_is_no_lab_notebook(page):
    text = _text(page)
    if page == README:       # its cost table names the commit of each row
        text = "\n".join(l for l in text.splitlines() if not l.startswith("|"))
    marks = _NOTEBOOK.findall(text)
    assert not marks, f"{page.relative_to(ROOT)}: {marks} (measurements go to docs/measurements/)"


@pytest.mark.parametrize("page", sorted(MEASUREMENTS.glob("*.md")), ids=lambda p: p.name)
def test_every_measurement_page_names_commit_machine_and_command(page):
    text = _text(page)
    if page.name == "README.md":
        assert "M1" in text and "M2" in text
        return
    assert re.search(r"`[0-9a-f]{7}`", text), "no commit"
    assert re.search(r"\bM[12]\b", text), "no machine"
    assert re.search(r"^```sh\n", text, re.M), "no command"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    bad = []
    for target in _relative_links(page):
        file, _, fragment = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if ROOT.resolve() not in dest.parents or not dest.is_file():
            bad.append(f"{target}: no such file in the repository")
        elif fragment and dest.suffix == ".md" and fragment not in _anchors(dest):
            bad.append(f"{target}: no heading #{fragment} in {dest.relative_to(ROOT)}")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


def test_nothing_points_outside_the_repository():
    # Built from pieces so that this file does not match itself.
    patterns = [(prefix + "/" + "shared").encode() for prefix in ("..", "/work")]
    try:
        listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                                check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the tracked files are unknown")
    files = [ROOT / name for name in listed.decode().split("\0") if name]
    assert README in files
    hits = [f.relative_to(ROOT).as_posix() for f in files
            if f.is_file() and any(p in f.read_bytes() for p in patterns)]
    assert not hits, f"files pointing outside the repository: {hits}"


def test_readme_is_a_front_door():
    text = _text(README)
    assert len(text.splitlines()) <= README_MAX_LINES
    for command in README_COMMANDS:
        assert command in text


def test_fcm_options_named_in_the_docs_exist():
    named = {}
    for page in PAGES:
        for name in _FCM_OPTION.findall(_text(page)):
            # fcm_petsc* is the package (and its version attribute); fcm_coarse_* and
            # fcm_predict_* are PETSc's own options under the grid-sequencing and the
            # prediction's prefixes, not entries of FCM_OPTIONS
            if not name.startswith(("fcm_petsc", COARSE_PREFIX, PREDICT_PREFIX)):
                named.setdefault(name, page.relative_to(ROOT).as_posix())
    assert named, "the docs name no fcm_ option at all: the pattern is broken"
    unknown = {name: page for name, page in named.items() if name not in FCM_OPTIONS}
    assert not unknown, f"options not in fcm_petsc.solve.options.FCM_OPTIONS: {unknown}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_toml_examples_are_valid(page):
    blocks = re.findall(r"^```toml\n(.*?)^```", _text(page), re.S | re.M)
    for block in blocks:
        data = tomllib.loads(block)
        if "domain" in data:          # a whole scene, not a fragment of one
            parse_scene(block, f"{page.name} example")


# -- docs/scenes.md's key table against the reader ----------------------------------------------

_KEY_ROW = re.compile(r"^\| `(\[\[?[a-z.]+\]\]?)` \| `([a-z_]+)` \| [^|]+ \| ([^|]+) \|", re.M)
_MINIMAL = {"domain": {"width": 10.0, "depth": 5.0, "spacing": 0.5},
            "loads": [{"x": 5.0, "force": 1.0, "width": 1.0}]}


def _documented_keys() -> dict[tuple[str, str], str]:
    """(table, key) -> the default cell of docs/scenes.md's key table."""
    rows = _KEY_ROW.findall(_text(ROOT / "docs" / "scenes.md"))
    assert len(rows) > 10, "docs/scenes.md: key table not found"
    return {(table, key): default.strip() for table, key, default in rows}


def _reader_keys() -> set[tuple[str, str]]:
    """Every key the reader knows, from a scene written back with all defaults filled in."""
    d = dict(_MINIMAL, model={"background": {"family": "B", "q": 0.5}},
             output={"file": "out.h5"})
    keys = set()
    for table, body in tomllib.loads(scene_from_dict(d).to_toml()).items():
        if table == "solver":         # free-form PETSc options
            continue
        for entry in body if table == "loads" else [body]:
            for key, value in entry.items():
                keys.add(("[[loads]]" if table == "loads" else f"[{table}]", key))
                if isinstance(value, dict):
                    keys |= {(f"[{table}.{key}]", k) for k in value}
    return keys


def test_scene_keys_documented_are_the_readers():
    documented, known = set(_documented_keys()), _reader_keys()
    assert documented - known == set(), "documented keys the reader does not know"
    assert known - documented == set(), "keys the reader knows that docs/scenes.md leaves out"


def _table(d: dict, table: str) -> dict:
    name = table.strip("[]")
    return d[name][0] if name == "loads" else d.setdefault(name, {})


def test_scene_key_defaults_documented_are_the_readers():
    written = tomllib.loads(scene_from_dict(_MINIMAL).to_toml())
    checked = 0
    for (table, key), default in _documented_keys().items():
        if "." in table:              # [model.background]: only inside its own table
            continue
        if default == "required":
            d = {"domain": dict(_MINIMAL["domain"]), "loads": [dict(_MINIMAL["loads"][0])]}
            _table(d, table).pop(key)
            with pytest.raises(SceneError, match=f"{key}: required key missing"):
                scene_from_dict(d)
        elif default == "none":
            assert key not in _table(written, table)
        elif m := re.fullmatch(r"`([^`]+)`|([0-9.]+)", default):
            assert _table(written, table)[key] == tomllib.loads(f"v = {m[1] or m[2]}")["v"], \
                f"{table} {key}"
        else:                         # a default described in words (background)
            continue
        checked += 1
    assert checked >= 12, "too few defaults could be read from docs/scenes.md"
