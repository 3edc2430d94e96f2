"""The collective tests of tests/mpi, in process on every rank of ``mpirun -n 2`` and
``mpirun -n 4`` (4 ranks split lattices between rows, between columns and both ways).

Each rank reports its own outcomes (``FCM_MPI_RESULTS``, see tests/mpi/conftest.py): every
rank must have run the same tests, all passed, and mpirun must exit 0.  Pytest's exit 5 (no
tests collected) fails too.
"""
import json
import os
import re
import signal
import subprocess
import sys

import pytest

from conftest import COLLECTIVE_TESTS, MPI_ENV, ROOT

TIMEOUT = 600   # seconds: a rank stuck in a collective call must not hang the suite


def run_collective_tests(nprocs, results):
    cmd = ["mpirun", "-n", str(nprocs), sys.executable, "-m", "pytest", "-q", "-p",
           "no:cacheprovider", "--color=no", str(COLLECTIVE_TESTS)]
    env = dict(os.environ, **MPI_ENV, FCM_MPI_RESULTS=str(results))
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        out, _ = proc.communicate()
        pytest.fail(f"mpirun -n {nprocs} did not finish in {TIMEOUT} s:\n{out[-5000:]}")
    return proc.returncode, out


@pytest.mark.mpi
@pytest.mark.parametrize("nprocs, splits", [(2, {"rows", "columns"}),
                                            (4, {"rows", "columns", "both"})])
def test_collective_tests_pass_on_every_rank(tmp_path, nprocs, splits):
    code, out = run_collective_tests(nprocs, tmp_path)
    ranks = []
    for r in range(nprocs):
        path = tmp_path / f"rank{r}.json"
        assert path.exists(), f"rank {r} wrote no results (mpirun exit {code}):\n{out[-5000:]}"
        ranks.append(json.loads(path.read_text()))
    failures = [f"rank {rec['rank']}: {name} {t['outcome']} ({t['when']})\n{t['report']}"
                for rec in ranks for name, t in rec["tests"].items() if t["outcome"] != "passed"]
    assert not failures, "\n\n".join(failures)[-20000:]
    assert [rec["exitstatus"] for rec in ranks] == [0] * nprocs, out[-5000:]
    assert code == 0, out[-5000:]
    names = set(ranks[0]["tests"])
    assert all(set(rec["tests"]) == names for rec in ranks), "ranks ran different tests"
    assert all(rec["size"] == nprocs for rec in ranks)
    # every split ran (the tests assert the split they got), and every module contributed
    ran = {part for n in names for part in re.split(r"[\[\]-]", n)}
    assert splits <= ran, (splits, sorted(names))
    modules = {n.split("::")[0].rsplit("/", 1)[-1] for n in names}
    assert modules == {p.name for p in COLLECTIVE_TESTS.glob("test_*.py")}, modules
