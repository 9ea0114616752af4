"""``detservo data synth``: determinism, ground-truth fields, atomic writing, CLI."""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from detservo.cli import main
from detservo.datasets import load
from detservo.datasets.synth import (
    DEFAULT_CONFIG,
    ImageMaker,
    load_synth_config,
    split_assignment,
    synthesize,
)
from detservo.datasets.validate import validate
from tests.scene.helpers import projected_box, surface_points


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def synth_pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("synth")
    one, two = tmp / "one" / "synth", tmp / "two" / "synth"  # one name: one dataset.yaml
    synthesize(one, 10, seed=7, workers=1, progress=False)
    synthesize(two, 10, seed=7, workers=2, progress=False)
    return one, two


def test_same_seed_gives_same_bytes_whatever_the_worker_count(synth_pair, tmp_path):
    one, two = synth_pair
    a, b = _files(one), _files(two)
    assert a.keys() == b.keys()
    assert all(a[k] == b[k] for k in a)
    synthesize(tmp_path / "other", 3, seed=8, workers=1, progress=False)
    other = _files(tmp_path / "other")
    jpgs = [k for k in other if k.endswith(".jpg")]
    assert jpgs and all(other[k] != a.get(k) for k in jpgs)


def test_dataset_validates_and_carries_ground_truth(synth_pair):
    root = synth_pair[0]
    assert validate(root).ok
    ds = load(root)
    assert ds.class_names == ["workpiece", "conveyor", "slide"]
    assert {c.name: (c.width, c.height) for c in ds.classes}["slide"] == (0.0585, 0.02)
    assert sorted(ds.splits) == ["test", "train", "val"]
    assert sum(len(s) for s in ds.splits.values()) == 10
    n_ann = 0
    for split in ds.splits.values():
        for rec in split.images:
            cam = rec["camera"]
            assert np.asarray(cam["K"]).shape == (3, 3) and len(cam["dist"]) == 5
            assert np.asarray(cam["T_world_camera"]).shape == (4, 4)
            for ann in split.annotations_of(rec["id"]):
                n_ann += 1
                assert 0.25 <= ann["visibility"] <= 1 and isinstance(ann["truncated"], bool)
                kind = ds.class_names[ann["category_id"]]
                x, y, w, h = ann["bbox"]
                want = projected_box(cam, surface_points(ann["object"], kind))
                # occlusion and the image border only shrink a box: it lies inside the projection
                assert x >= want[0] - 1 and y >= want[1] - 1
                assert x + w <= want[2] + 1 and y + h <= want[3] + 1
                if not ann["truncated"] and ann["visibility"] > 0.999:
                    np.testing.assert_allclose([x, y, x + w, y + h], want, atol=1.0)
    assert n_ann > 0


def test_split_assignment_follows_the_fractions():
    names = split_assignment(100, 3, {"train": 0.8, "val": 0.1, "test": 0.1})
    assert [names.count(k) for k in ("train", "val", "test")] == [80, 10, 10]
    assert names == split_assignment(100, 3, {"train": 0.8, "val": 0.1, "test": 0.1})
    assert names != split_assignment(100, 4, {"train": 0.8, "val": 0.1, "test": 0.1})


def test_a_failed_run_leaves_no_dataset(tmp_path, monkeypatch):
    original = ImageMaker.__call__

    def failing(self, index):
        if index == 3:
            raise KeyboardInterrupt  # as if the user pressed Ctrl-C mid-run
        return original(self, index)

    monkeypatch.setattr(ImageMaker, "__call__", failing)
    with pytest.raises(KeyboardInterrupt):
        synthesize(tmp_path / "out", 6, seed=0, workers=1, progress=False)
    assert list(tmp_path.iterdir()) == []


def test_cli_writes_a_dataset_and_rejects_a_misspelt_key(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(["data", "synth", "--out", str(out), "--n", "3", "--workers", "1"]) == 0
    assert "3 images" in capsys.readouterr().out
    coco = json.loads((out / "annotations" / "train.json").read_text())
    assert all("camera" in r for r in coco["images"])
    # an existing output is refused unless --overwrite
    assert main(["data", "synth", "--out", str(out), "--n", "3", "--workers", "1"]) == 1
    cfg = yaml.safe_load(DEFAULT_CONFIG.read_text())
    cfg["spec"] = str(DEFAULT_CONFIG.parent / "rcll.yaml")
    cfg["view"]["distnce"] = cfg["view"].pop("distance")
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    assert (
        main(["data", "synth", "--out", str(tmp_path / "x"), "--n", "2", "--config", str(bad)]) == 1
    )
    err = capsys.readouterr().err
    assert "view.distnce" in err and str(bad) in err


def test_the_dataset_is_named_after_out_as_import_and_merge_name_theirs(tmp_path, cli):
    from detservo.datasets.importer import import_dataset
    from detservo.datasets.toy import write_toy_darknet

    imported = tmp_path / "mine"
    import_dataset(write_toy_darknet(tmp_path / "dark", n=4, seed=1), "darknet", imported)
    assert load(imported).spec.name == "mine"
    out = tmp_path / "shots-1"
    assert cli("data", "synth", "--out", out, "--n", "2", "--workers", "1").code == 0
    spec = load(out).spec
    assert spec.name == "shots-1"
    assert spec.provenance["config"]["name"] == load_synth_config(None)[0].name  # kept
    named = tmp_path / "named"
    r = cli("data", "synth", "--out", named, "--n", "2", "--workers", "1", "--name", "rig-a")
    assert r.code == 0, r.err
    assert load(named).spec.name == "rig-a"


def test_a_killed_run_leaves_no_dataset_at_out(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "ds"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "detservo.cli",
            "data",
            "synth",
            "--out",
            str(out),
            "--n",
            "500",
            "--workers",
            "1",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while not list(tmp_path.glob(".ds.tmp-*/images/*/*.jpg")) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert list(tmp_path.glob(".ds.tmp-*/images/*/*.jpg")), "the run wrote no image in 60 s"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not out.exists()


def test_one_split_holds_every_image_with_the_same_pixels(synth_pair, tmp_path):
    synthesize(tmp_path / "test-only", 10, seed=7, workers=1, progress=False, split="test")
    ds = load(tmp_path / "test-only")
    assert list(ds.splits) == ["test"] and len(ds["test"]) == 10
    assert ds.spec.provenance["command"] == "detservo data synth --n 10 --seed 7 --split test"
    synthesize(tmp_path / "cfg", 1, seed=7, workers=1, progress=False, config=DEFAULT_CONFIG)
    command = load(tmp_path / "cfg").spec.provenance["command"]
    assert command == f"detservo data synth --n 1 --seed 7 --config {DEFAULT_CONFIG}"
    # the split changes where images go, not what is rendered
    ref = load(synth_pair[0])
    ref_by_index = {Path(r["file_name"]).stem: r for s in ref.splits.values() for r in s.images}
    for rec in ds["test"].images:
        twin = ref_by_index[Path(rec["file_name"]).stem]
        assert (tmp_path / "test-only" / "images" / rec["file_name"]).read_bytes() == (
            synth_pair[0] / "images" / twin["file_name"]
        ).read_bytes()
    with pytest.raises(Exception, match="plain split name"):
        synthesize(tmp_path / "bad", 2, seed=7, workers=1, progress=False, split="../x")


STUDY_CONFIGS = Path(__file__).resolve().parents[2] / "studies" / "configs"


@pytest.mark.parametrize(
    "path",
    sorted(DEFAULT_CONFIG.parent.glob("rcll-synth*.yaml")) + sorted(STUDY_CONFIGS.glob("*.yaml")),
    ids=lambda p: p.name,
)
def test_shipped_synth_configs_load(path):
    """The shipped generator config and those of studies/configs/ parse with strict keys
    and finds its spec (the commands in their headers run them)."""
    cfg, base = load_synth_config(path)
    assert (base / cfg.spec).is_file()
    assert cfg.name == path.stem or path.parent == STUDY_CONFIGS
