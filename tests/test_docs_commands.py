"""The documented commands run as written.

A ``sh`` block marked ``<!-- runs in tests/test_docs_commands.py -->`` (the README's "running
by hand", the tutorial, install.md, cluster.md's checks) is executed, the marked blocks of a
page in order, in a fresh directory that looks like a checkout after ``make setup``: ``jobs/``
is the repository's, ``.venv/bin/`` holds fcm-run, fcm-post, fcm-bench and python for this
checkout.  The environment is the caller's without the Open MPI and OpenMP variables the
Makefile exports, so a page that needs them must export them itself.  ``make run`` stands for
the Makefile's recipe.  Every other ``sh`` block of the guide is checked without running:
each command names a known program, ``make`` targets exist, and the repository files it names
exist.
"""
from __future__ import annotations

import os
import re
import shlex
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARK = "<!-- runs in tests/test_docs_commands.py -->"
RUN_PAGES = ["README.md", "docs/tutorial.md", "docs/install.md", "docs/cluster.md"]
CHECKED_PAGES = ["README.md", *sorted(p.relative_to(ROOT).as_posix()
                                      for p in (ROOT / "docs").rglob("*.md"))]
#: What the Makefile exports; the pages must export what they need of it.
MAKE_ENV = ("OMPI_ALLOW_RUN_AS_ROOT", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM",
            "OMPI_MCA_rmaps_base_oversubscribe", "OMP_NUM_THREADS")
ENTRY_POINTS = {"fcm-run": "fcm_petsc.app.cli", "fcm-post": "postprocess",
                "fcm-bench": "fcm_petsc.bench"}
KNOWN = {"make", "mpirun", "srun", "sbatch", "export", "sed", "mkdir", "cp", "bash", "for",
         "do", "done", "python3", "cd", "git", ".venv/bin/fcm-run", ".venv/bin/fcm-post",
         ".venv/bin/fcm-bench", ".venv/bin/python", ".venv/bin/pip", "jobs/depth_study"}

_BLOCK = re.compile(r"^```sh\n(.*?)^```", re.S | re.M)


def _blocks(page: str, marked: bool) -> list[str]:
    text = (ROOT / page).read_text()
    found = []
    for m in _BLOCK.finditer(text):
        before = text[:m.start()].rstrip("\n").rsplit("\n", 1)[-1]
        if (before.strip() == MARK) == marked:
            found.append(m.group(1))
    return found


def _make_recipe(target: str) -> str:
    """The Makefile's recipe of ``target`` with its exports, its variables at their defaults
    and the set-up (done by the sandbox) left out."""
    text = (ROOT / "Makefile").read_text()
    exports = re.findall(r"^export (\w+) := (.*)$", text, re.M)
    recipe = re.search(rf"^{target}:.*\n((?:\t.*\n)+)", text, re.M).group(1)
    lines = [f"export {k}={v}" for k, v in exports]
    for line in recipe.splitlines():
        line = line.strip().lstrip("@")
        line = line.replace("$(MPIRUN)", "mpirun -n 2").replace("$(VENV)", ".venv")
        lines.append(line)
    return "(\n" + "\n".join(lines) + "\n)"


def _sandbox(tmp_path: Path) -> tuple[Path, dict]:
    (tmp_path / "jobs").symlink_to(ROOT / "jobs")
    bin_dir = tmp_path / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    for name, module in ENTRY_POINTS.items():
        _script(bin_dir / name, f'exec "{sys.executable}" -m {module} "$@"')
    _script(bin_dir / "python", f'exec "{sys.executable}" "$@"')
    env = {k: v for k, v in os.environ.items() if k not in MAKE_ENV}
    env["PYTHONPATH"] = str(ROOT)
    return tmp_path, env


def _script(path: Path, body: str) -> None:
    path.write_text(f"#!/bin/sh\n{body}\n")
    path.chmod(path.stat().st_mode | stat.S_IEXEC)


def _run_page(page: str, tmp_path: Path) -> subprocess.CompletedProcess:
    blocks = _blocks(page, marked=True)
    assert blocks, f"{page}: no block marked to run"
    script = "\n".join(blocks)
    script = re.sub(r"^make (run)\s*(#.*)?$", lambda m: _make_recipe(m.group(1)), script,
                    flags=re.M)
    cwd, env = _sandbox(tmp_path)
    return subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900)


@pytest.mark.mpi
@pytest.mark.slow
def test_the_tutorial_runs_as_written(tmp_path):
    r = _run_page("docs/tutorial.md", tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    for name in ("runs/normal.h5", "runs/post/normal_depths.png", "runs/post/summary.json",
                 "runs/tilted.h5", "runs/post-tilted/tilted_force_planes.png"):
        assert (tmp_path / name).is_file(), name
    # what the tutorial shows: the planes the domain rule chose, the files written
    page = (ROOT / "docs" / "tutorial.md").read_text()
    for line in ("wrote runs/normal.h5 (and normal.xmf, normal.json beside it)",
                 "wrote runs/post/summary.json and 1 figure: normal_depths.png"):
        assert line in r.stdout and line in page, line
    planes = re.findall(r"^ {5,6}(\d+\.\d{3}) ", r.stdout, re.M)[:6]
    assert planes == ["2.670", "5.340", "8.010", "10.680", "13.350", "16.020"], planes
    assert all(f"      {z} " in page or f"     {z} " in page for z in planes)
    assert "warning" not in r.stderr


@pytest.mark.mpi
@pytest.mark.slow
@pytest.mark.parametrize("page", ["README.md", "docs/install.md", "docs/cluster.md"])
def test_the_marked_commands_run_as_written(page, tmp_path):
    r = _run_page(page, tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    if page == "docs/cluster.md":
        assert "True" in r.stdout and (tmp_path / "runs" / "sbatch-normal.h5").is_file()
    else:
        assert (tmp_path / "runs" / "normal.h5").is_file()


def _commands(block: str) -> list[list[str]]:
    """The commands of a block: continuation lines joined, comments and blank lines left out,
    leading VAR=value assignments dropped."""
    joined = re.sub(r"\\\n\s*", " ", block)
    commands = []
    for line in joined.splitlines():
        line = line.split(" #")[0].strip()
        if not line or line.startswith("#"):
            continue
        words = shlex.split(line)
        while words and re.fullmatch(r"[A-Z_]+=.*", words[0]):
            words = words[1:]
        if words:
            commands.append(words)
    return commands


def _make_targets() -> set[str]:
    return set(re.findall(r"^([a-z][a-z-]*):", (ROOT / "Makefile").read_text(), re.M))


@pytest.mark.parametrize("page", CHECKED_PAGES)
def test_every_documented_command_names_known_programs_and_existing_files(page):
    bad = []
    for block in _blocks(page, marked=False) + _blocks(page, marked=True):
        for words in _commands(block):
            program = words[0]
            if program not in KNOWN:
                bad.append(f"unknown program {program!r} in {' '.join(words)}")
                continue
            if program == "make":
                bad += [f"no make target {t}" for t in words[1:] if t not in _make_targets()]
            for word in words[1:]:
                path = word.split("=", 1)[-1]
                if re.match(r"(jobs|docs|fcm_petsc|postprocess|tests)/[\w./-]+$", path) \
                        and "$" not in path and not (ROOT / path).exists():
                    bad.append(f"{path}: no such file in the repository ({' '.join(words)})")
            if program == ".venv/bin/python" and words[1:3] == ["-m", "fcm_petsc.bench"]:
                from fcm_petsc.bench.cli import CHOICES
                study = words[3] if len(words) > 3 else ""
                if study not in CHOICES:
                    bad.append(f"fcm-bench study {study!r} unknown")
    assert not bad, f"{page}: " + "; ".join(bad)


def test_mpirun_in_the_readme_fits_the_documented_machine():
    """The documented machine has 2 cores: the README launches at most 2 ranks."""
    text = (ROOT / "README.md").read_text()
    ranks = [int(n) for n in re.findall(r"mpirun -n (\d+)", text)]
    assert ranks and max(ranks) <= 2
