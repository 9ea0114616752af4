import shutil

import pytest

from detservo.datasets.importer import import_dataset
from detservo.datasets.toy import write_toy_darknet


@pytest.fixture(scope="session")
def _tiny_master(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    obj = write_toy_darknet(root / "src", n=8, seed=7, size=(128, 96), val_fraction=0.25)
    import_dataset(obj, "darknet", root / "ds", workers=1)
    return root / "ds"


@pytest.fixture
def tiny(_tiny_master, tmp_path):
    """A canonical 8-image dataset (6 train, 2 val) of 128 x 96 toy images."""
    dst = tmp_path / "tiny"
    shutil.copytree(_tiny_master, dst)
    return dst
