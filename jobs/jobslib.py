"""Shared helpers of the campaign scripts in ``jobs/`` (``jobs/paper``, ``jobs/depth_study``).

Running ``fcm-run`` under a launcher with progress lines, writing scene TOML, guarding output
folders, and finding the project's Python.  Serial code: no PETSc, no MPI imports here.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: Written into every output folder a campaign script creates; a non-empty folder without it is
#: not ours, and is left alone unless the user passes --force.
MARKER = ".fcm-campaign"
#: Open MPI refuses to run as root without these; oversubscription lets 2 ranks share busy cores.
MPI_ENV = {"OMPI_ALLOW_RUN_AS_ROOT": "1", "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1",
           "OMPI_MCA_rmaps_base_oversubscribe": "1", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def use_project_python() -> None:
    """Re-execute under the project's venv (``ROOT/.venv`` or ``$FCM_PYTHON``) when the current
    interpreter lacks h5py or matplotlib, so that ``jobs/paper`` works when run directly."""
    try:
        import h5py  # noqa: F401
        import matplotlib  # noqa: F401
        import postprocess  # noqa: F401
        return
    except ImportError:
        pass
    candidate = Path(os.environ.get("FCM_PYTHON", ROOT / ".venv" / "bin" / "python"))
    if candidate.exists() and Path(sys.executable).resolve() != candidate.resolve():
        os.execv(str(candidate), [str(candidate), *sys.argv])
    sys.exit(f"{Path(sys.argv[0]).name}: needs h5py, matplotlib and the project "
             f"(run `make setup`, or set FCM_PYTHON to the project's python)")


def exit_meaning(status: int) -> str:
    """What fcm-run's exit ``status`` means (``fcm_petsc.errors.EXIT_STATUSES``)."""
    from fcm_petsc.errors import EXIT_STATUSES   # here: the project may not be importable yet
    return EXIT_STATUSES.get(status, "?")


def format_seconds(seconds: float) -> str:
    minutes, sec = divmod(int(round(seconds)), 60)
    return f"{minutes}:{sec:02d}"


# --- scenes ----------------------------------------------------------------------------------

def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")


def load_force(text: str) -> float:
    """``argparse`` type of the jobs' ``--load``: a force in (0, 1000] (peaks are reported per
    unit force; 1000 is the strongest load the hard-case table measured)."""
    try:
        force = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 < force <= 1e3:
        raise argparse.ArgumentTypeError(f"{force:g}: the force must be in (0, 1000]")
    return force


def scene_toml(scene: Mapping[str, Any], comment: str = "") -> str:
    """TOML text of a scene dict (tables of scalars, ``loads`` as an array of tables)."""
    lines = [f"# {line}".rstrip() for line in comment.splitlines()]
    for table in ("domain", "model", "numerics", "solver", "output"):
        if table in scene:
            lines += ["", f"[{table}]"] + [f"{k} = {_toml_value(v)}" for k, v in scene[table].items()]
    for load in scene.get("loads", []):
        lines += ["", "[[loads]]"] + [f"{k} = {_toml_value(v)}" for k, v in load.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


def normal_scene(width: float, depth: float, spacing: float, loads: Sequence[tuple],
                 surface: str = "traction", lateral: str = "open", background: Any = "isotropic",
                 linearize: bool = False, solver: Mapping[str, Any] | None = None) -> dict:
    """A scene dict; ``loads`` as (x, force, angle, width) tuples."""
    scene: dict[str, Any] = {
        "domain": {"width": width, "depth": depth, "spacing": spacing, "lateral": lateral,
                   "surface": surface},
        "model": {"effects": ["splitting", "merging"], "merge_weight": 1.0,
                  "linearize": linearize, "background": background},
        "loads": [{"x": x, "force": f, "angle": a, "width": w} for x, f, a, w in loads]}
    if solver:
        scene["solver"] = dict(solver)
    return scene


# --- output folders --------------------------------------------------------------------------

def prepare_output_dir(path: Path, force: bool = False) -> Path:
    """Create ``path`` (or reuse it if a campaign script made it).  A non-empty folder without
    the marker is refused (SystemExit) unless ``force``: the scripts never overwrite files they
    did not make."""
    path = path.resolve()
    if path.exists():
        if not path.is_dir():
            sys.exit(f"error: {path} exists and is not a directory")
        if any(path.iterdir()) and not (path / MARKER).exists() and not force:
            sys.exit(f"error: {path} is not empty and was not made by a jobs/ script; "
                     f"choose another --out or pass --force")
    path.mkdir(parents=True, exist_ok=True)
    (path / MARKER).write_text("made by fcm-petsc jobs/ scripts; files here may be replaced\n")
    return path


# --- running fcm-run -------------------------------------------------------------------------

def launcher_command(launcher: str, nprocs: int) -> list[str]:
    """The launcher words: ``{np}`` in ``launcher`` is replaced by the rank count; an empty
    launcher runs one serial process."""
    return shlex.split(launcher.replace("{np}", str(nprocs))) if launcher.strip() else []


@dataclass
class RunOutcome:
    name: str
    status: int
    seconds: float
    output: Path
    log: Path
    errors: list[str] = field(default_factory=list)

    @property
    def has_file(self) -> bool:
        return self.output.exists() and self.status in (0, 3)


def run_fcm(name: str, scene: Path, output: Path, log: Path, *, launcher: str, nprocs: int,
            petsc: Sequence[str] = (), say: Callable[[str], None] = print,
            heartbeat: float = 10.0) -> RunOutcome:
    """Run ``fcm-run scene -o output --overwrite`` under the launcher, teeing its output to
    ``log``; every ``heartbeat`` seconds print the latest Newton step line."""
    cmd = [*launcher_command(launcher, nprocs), sys.executable, "-m", "fcm_petsc.app.cli",
           str(scene), "-o", str(output), "--overwrite", *petsc]
    env = dict(os.environ, **MPI_ENV)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH", "")]))
    start = time.monotonic()
    last_line = [""]
    errors: list[str] = []
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as log_file:
        log_file.write("$ " + " ".join(shlex.quote(c) for c in cmd) + "\n")
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                env=env, cwd=ROOT)
        done = threading.Event()

        def beat() -> None:
            while not done.wait(heartbeat):
                step = last_line[0].strip()
                say(f"      … {format_seconds(time.monotonic() - start)} in {name}"
                    + (f": {step}" if step else ""))

        ticker = threading.Thread(target=beat, daemon=True)
        ticker.start()
        assert proc.stdout is not None
        for line in proc.stdout:
            log_file.write(line)
            if line.lstrip().startswith(("step", "load continuation")):
                last_line[0] = line
            if line.startswith("fcm-run: error") or line.startswith("fcm-run: warning"):
                errors.append(line.rstrip())
        status = proc.wait()
        done.set()
        ticker.join()
    return RunOutcome(name, status, time.monotonic() - start, output, log, errors)
