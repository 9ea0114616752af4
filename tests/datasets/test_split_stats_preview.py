"""split (stratified, seeded), stats and preview."""

import json

import cv2
import numpy as np
import pytest

from detservo.datasets import load
from detservo.datasets.imageio import read_rgb
from detservo.datasets.split import assign_splits
from detservo.errors import DetservoError


def test_assign_splits_stratifies_every_class():
    rng = np.random.default_rng(5)
    # class 2 is rare: only 4 of 300 images
    classes = [
        set(rng.choice(2, size=rng.integers(1, 3), replace=False).tolist()) for _ in range(296)
    ]
    classes += [{2}, {2, 0}, {2}, {2, 1}]
    names = assign_splits(classes, {"train": 0.8, "val": 0.1, "test": 0.1}, 3, seed=0)
    for split in ("train", "val", "test"):
        held = set().union(*(c for c, n in zip(classes, names, strict=True) if n == split))
        assert held == {0, 1, 2}, split
    counts = {s: names.count(s) for s in ("train", "val", "test")}
    assert abs(counts["train"] - 240) <= 3 and abs(counts["val"] - 30) <= 3
    for c in (0, 1):  # per-class fractions follow the split fractions
        n_c = sum(c in s for s in classes)
        in_val = sum(c in s for s, n in zip(classes, names, strict=True) if n == "val")
        assert abs(in_val / n_c - 0.1) < 0.02
    assert assign_splits(classes, {"train": 0.8, "val": 0.1, "test": 0.1}, 3, seed=0) == names
    assert assign_splits(classes, {"train": 0.8, "val": 0.1, "test": 0.1}, 3, seed=1) != names


def test_too_rare_class_is_an_error():
    with pytest.raises(DetservoError, match="class 1 is in only 2 image"):
        assign_splits([{0}] * 10 + [{1}, {1}], {"train": 0.8, "val": 0.1, "test": 0.1}, 2)


def test_split_command_rewrites_annotations(canonical, cli):
    before = load(canonical)
    ids = sorted(r["id"] for s in before.splits.values() for r in s.images)
    r = cli("data", "split", canonical, "--val", "0.25", "--test", "0.25", "--seed", "3")
    assert r.code == 0, r.err
    after = load(canonical)
    assert list(after.splits) == ["train", "val", "test"]
    assert sorted(r["id"] for s in after.splits.values() for r in s.images) == ids
    n_ann = sum(len(s.annotations) for s in before.splits.values())
    assert sum(len(s.annotations) for s in after.splits.values()) == n_ann
    assert cli("data", "validate", canonical).code == 0


def test_stats_counts_and_plot(canonical, cli, tmp_path):
    r = cli("data", "stats", canonical, "--json", "--plot", tmp_path / "s.png")
    assert r.code == 0, r.err
    stats = json.loads(r.out)
    ds = load(canonical)
    for split_name, split in ds.splits.items():
        for c, name in enumerate(ds.class_names):
            want = sum(1 for a in split.annotations if a["category_id"] == c)
            assert stats["splits"][split_name]["classes"][name]["instances"] == want
    assert read_rgb(tmp_path / "s.png").shape[0] > 200


def test_preview_draws_boxes(canonical, cli, tmp_path):
    out = tmp_path / "p.png"
    r = cli("data", "preview", canonical, "--split", "train", "--n", "4", "--out", out)
    assert r.code == 0, r.err
    grid = read_rgb(out)
    assert grid.shape[0] > 400 and grid.shape[1] > 600
    # the class colours appear in the grid (boxes are drawn)
    for colour in ((40, 110, 255), (40, 200, 60)):
        assert np.any(np.all(grid == colour, axis=2))
    r = cli("data", "preview", canonical, "--split", "nope", "--out", out)
    assert r.code == 1 and "no split 'nope'" in r.err


@pytest.mark.slow
def test_perf_dataset_rows(cli, tmp_path):
    r = cli("perf", "--group", "datasets", "--quick", "--out", tmp_path / "perf.json")
    assert r.code == 0, r.err
    rows = json.loads((tmp_path / "perf.json").read_text())["rows"]
    assert [row["name"] for row in rows] == ["data import (darknet)", "data validate"]
    assert all(row["value"] > 0 and row["unit"] == "images/s" for row in rows)


def test_preview_with_augmentation_shows_pairs(canonical, cli, tmp_path):
    out = tmp_path / "aug.png"
    r = cli(
        "data",
        "preview",
        canonical,
        "--split",
        "train",
        "--n",
        "2",
        "--augment",
        "training/augment-paper.yaml",
        "--out",
        out,
    )
    assert r.code == 0, r.err
    plain = tmp_path / "plain.png"
    assert (
        cli("data", "preview", canonical, "--split", "train", "--n", "2", "--out", plain).code == 0
    )
    # two cells per image (before | after) instead of one
    a, b = read_rgb(out).shape, read_rgb(plain).shape
    assert a[0] * a[1] > 1.8 * b[0] * b[1]


def test_assign_groups_keeps_groups_whole_and_fills_every_split():
    from detservo.datasets.split import assign_groups

    fractions = {"train": 0.7, "val": 0.15, "test": 0.15}
    sizes = [120, 80, 60, 62, 70, 30, 29]
    names = assign_groups(sizes, fractions, seed=0)
    assert len(names) == len(sizes) and set(names) == {"train", "val", "test"}
    share = {s: sum(n for n, k in zip(sizes, names, strict=True) if k == s) for s in fractions}
    assert share["train"] > share["val"] and share["train"] > share["test"]
    assert assign_groups(sizes, fractions, seed=0) == names  # seeded
    # the largest group goes where most images are wanted
    assert names[0] == "train"
    # one tiny group per small split even when the big ones alone would meet the shares
    assert set(assign_groups([500, 400, 1, 1], fractions, seed=3)) == {"train", "val", "test"}
    with pytest.raises(DetservoError, match=r"2 folder\(s\) are too few to split by folder"):
        assign_groups([10, 10], fractions)


def test_split_by_folder_puts_no_folder_in_two_splits(tmp_path, cli):
    rng = np.random.default_rng(2)
    src = tmp_path / "src"
    folders = {"day1/r4": 6, "day1/r7": 5, "day2/r2": 4, "day2/r6": 3}
    for folder, n in folders.items():
        (src / folder).mkdir(parents=True)
        for i in range(n):
            cv2.imwrite(str(src / folder / f"{i}.jpg"), rng.integers(0, 255, (40, 60, 3), np.uint8))
            (src / folder / f"{i}.txt").write_text(f"{i % 2} 0.5 0.5 0.2 0.2\n")
    (src / "obj.names").write_text("a\nb\n")
    assert cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds").code == 0
    r = cli("data", "split", tmp_path / "ds", "--by-folder", "--val", "0.2", "--test", "0.2")
    assert r.code == 0, r.err
    ds = load(tmp_path / "ds")
    seen = {}
    for name, split in ds.splits.items():
        for rec in split.images:
            folder = rec["file_name"].rsplit("/", 1)[0]
            assert seen.setdefault(folder, name) == name, folder
    assert set(seen) == set(folders) and set(seen.values()) == {"train", "val", "test"}
    assert sum(len(s.images) for s in ds.splits.values()) == sum(folders.values())
    for name in ds.splits:
        info = json.loads((tmp_path / "ds" / "annotations" / f"{name}.json").read_text())["info"]
        assert info["folders"] == sorted(f for f, s in seen.items() if s == name)
        assert f"  {name}: " in r.out
