"""The policy scenarios of tests/test_policies.py and tests/test_policies_line.py, with the same
assertions, on the in-process tier (tests/policy_checks.py --in-process: the twin's models in one
process, simulators/inprocess/): no sockets, no network namespace, a fraction of the time."""

from __future__ import annotations

import pytest

from tests import test_policies, test_policies_line
from tests.sims import run_apart

for _module in (test_policies, test_policies_line):
    globals().update({name: test for name, test in vars(_module).items() if name.startswith("test_")})


@pytest.fixture(scope="module")
def seen() -> dict:
    return run_apart("tests.policy_checks", "scenarios", "--in-process", "--workers=1", timeout_s=900)["scenarios"]
