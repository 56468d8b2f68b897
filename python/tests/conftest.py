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


@pytest.fixture
def deep_model(tmp_path):
    """A model that nests 60,000 deep once its signals are inlined: 20,000 signals, each
    the one before it halved plus one, from s0 = 0, so that its output y is 2."""
    lines = ["model Long {", "    param R = 1 ohm", "    param Cc = 1 F",
             "    element c: C(electrical, c = Cc)", "    element r: R(electrical, r = R)",
             "    junction j: 0", "    bond c -> j -> r", "    controller k {",
             "        signal s0 = c.e / 1 V"]
    lines += [f"        signal s{i} = s{i - 1} * 0.5 + 1" for i in range(1, 20001)]
    lines += ["    }", "    output y = k.s20000", "}"]
    path = tmp_path / "long.shhs"
    path.write_text("\n".join(lines) + "\n")
    return path
