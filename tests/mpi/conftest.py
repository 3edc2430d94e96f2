"""Collective tests: run on every rank of ``mpirun -n N python -m pytest tests/mpi`` (N >= 2).

``tests/test_collective.py`` launches them on 2 and 4 ranks from the ordinary suite, which
does not collect this directory itself (see ``tests/conftest.py``).  With
``FCM_MPI_RESULTS=DIR`` each rank writes its outcomes to ``DIR/rank<r>.json``, so that a
failure on any rank is reported, not only what reaches mpirun's merged output.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from collective import RANK, SIZE, SPLITS

RESULTS = os.environ.get("FCM_MPI_RESULTS")
_outcomes: dict[str, dict[str, str]] = {}


def pytest_configure(config):
    if SIZE < 2:
        raise pytest.UsageError("tests/mpi holds collective tests: run them under "
                                "mpirun -n 2 or more (tests/test_collective.py does)")


def pytest_generate_tests(metafunc):
    if "split" in metafunc.fixturenames:
        metafunc.parametrize("split", SPLITS)


def pytest_runtest_logreport(report):
    if report.when == "call" or report.outcome != "passed":
        previous = _outcomes.get(report.nodeid)
        if previous is None or previous["outcome"] == "passed":
            _outcomes[report.nodeid] = {"outcome": report.outcome, "when": report.when,
                                        "report": report.longreprtext}


def pytest_sessionfinish(session, exitstatus):
    if RESULTS:
        record = {"rank": RANK, "size": SIZE, "exitstatus": int(exitstatus),
                  "tests": _outcomes}
        Path(RESULTS, f"rank{RANK}.json").write_text(json.dumps(record, indent=1))
