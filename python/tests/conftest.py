"""The tests run from the repository's root, where the models and the CLI are."""

import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def at_the_root(monkeypatch):
    monkeypatch.chdir(ROOT)


@pytest.fixture
def cli():
    """The release build of the command line, which the test command builds first."""
    path = ROOT / "target" / "release" / "shhs"
    if not path.exists():
        pytest.fail(f"{path} is missing: run `cargo build --release` first")
    return str(path)
