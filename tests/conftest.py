"""Shared fixtures. Real-data tests read $MOVEINT_DATA_DIR (default ../shared/data).

When CI=true a missing data directory fails those tests instead of skipping them.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def real_data_dir() -> Path:
    return Path(os.environ.get("MOVEINT_DATA_DIR") or REPO.parent / "shared" / "data")


def require_file(rel: str) -> Path:
    path = real_data_dir() / rel
    if not path.is_file():
        msg = (f"real data file {path} is missing; set MOVEINT_DATA_DIR to the directory that "
               "holds nuisi/ and buetepage_hr/ (or run `moveint data download NAME`)")
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return path


@pytest.fixture
def data_dir() -> Path:
    """The real data directory; both upstream files must be present."""
    require_file("nuisi/traj_data.npz")
    require_file("buetepage_hr/traj_data.npz")
    return real_data_dir()


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path_factory, monkeypatch):
    # Never let a test find (or write) files in the user's real cache directory.
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path_factory.mktemp("cache")))


@pytest.fixture
def kill_training(monkeypatch):
    """``kill_training(n)``: the next MoVEInt training is "killed" (KeyboardInterrupt) at its
    n-th validation, i.e. in epoch n - 1 after n - 1 finished epochs; returns a function that
    lets training run normally again."""
    from moveint.training import trainer

    real = trainer.validation_error

    def arm(n: int):  # noqa: ANN202
        calls = {"n": 0}

        def dies(*a, **k):  # noqa: ANN002, ANN003, ANN202
            calls["n"] += 1
            if calls["n"] == n:
                raise KeyboardInterrupt
            return real(*a, **k)

        monkeypatch.setattr(trainer, "validation_error", dies)
        return lambda: monkeypatch.setattr(trainer, "validation_error", real)
    return arm
