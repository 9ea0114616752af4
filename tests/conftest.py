"""Shared fixtures: small generated datasets in tmp folders, and a CLI runner."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from detservo.cli import main
from detservo.datasets.toy import write_toy_darknet

# an exported toy SSDlite model (toy_ds, ssd_checkpoint, exported), shared by export,
# evaluation and servo tests; built once per session, only when a test asks for it
pytest_plugins = ["tests.export.fixtures"]


@pytest.fixture(scope="session")
def _toy_darknet_master(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("toy-darknet")
    write_toy_darknet(root, n=12, seed=3)
    return root


@pytest.fixture
def toy_darknet(_toy_darknet_master, tmp_path) -> Path:
    """A fresh copy of a 12-image AlexeyAB-layout darknet dataset; returns the obj.data path."""
    root = tmp_path / "darknet"
    shutil.copytree(_toy_darknet_master, root)
    return root / "data" / "obj.data"


@pytest.fixture
def canonical(toy_darknet, tmp_path) -> Path:
    """The toy dataset imported into canonical form."""
    from detservo.datasets.importer import import_dataset

    out = tmp_path / "canonical"
    import_dataset(toy_darknet, "darknet", out, workers=1)
    return out


class CliResult:
    def __init__(self, code: int, out: str, err: str):
        self.code, self.out, self.err = code, out, err

    @property
    def error_lines(self) -> list[str]:
        return [line for line in self.err.splitlines() if line.startswith("error:")]


@pytest.fixture
def cli(capsys):
    """Run ``detservo ARGS...`` in-process; returns exit code, stdout and stderr."""

    def run(*args) -> CliResult:
        code = main([str(a) for a in args])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run
