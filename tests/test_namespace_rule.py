"""A test that needs a private network namespace skips where none can be made, but fails under CI=true."""

from __future__ import annotations

import pytest

from simulators import netns
from tests import sims


def test_without_a_namespace_a_ci_run_fails_instead_of_skipping(monkeypatch) -> None:
    monkeypatch.setattr(netns, "available", lambda: "unshare -n -m failed: Operation not permitted")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="with CI=true that is a failure"):
        sims.require_private_namespace()


def test_without_a_namespace_a_local_run_skips(monkeypatch) -> None:
    monkeypatch.setattr(netns, "available", lambda: "unshare or ip (util-linux, iproute2) is not installed")
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="no private network namespace"):
        sims.require_private_namespace()


def test_with_a_namespace_nothing_is_skipped(monkeypatch) -> None:
    monkeypatch.setattr(netns, "available", lambda: "")
    monkeypatch.setenv("CI", "true")
    sims.require_private_namespace()
