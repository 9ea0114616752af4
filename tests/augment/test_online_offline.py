"""The online wrapper (DataLoader worker streams) and the offline expansion."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from detservo.augment import AugmentedSplit, augment_dataset, worker_init_fn
from detservo.datasets import DatasetSpec, DatasetWriter, load
from detservo.datasets.imageio import write_image

from .scenes import classify, colour_extent, rectangles_scene

ROOT = Path(__file__).resolve().parents[2]


def _write_dataset(out: Path, n_train=3, n_val=1, n_test=1, same_image=False) -> Path:
    spec = DatasetSpec.from_names("toy", ["c0", "c1", "c2", "c3"])
    rng = np.random.default_rng(0)
    first = rectangles_scene(120, 160, 3, rng, min_size=20, max_size=40, gap=6)
    with DatasetWriter(out, spec) as w:
        for split, n in (("train", n_train), ("val", n_val), ("test", n_test)):
            for i in range(n):
                image, boxes, labels = (
                    first if same_image else rectangles_scene(120, 160, 3, rng, 20, 40, 6)
                )
                name = w.reserve_name(f"{split}/img{i}.png")
                write_image(w.images_dir / name, image)
                w.add_image(
                    split,
                    name,
                    160,
                    120,
                    boxes,
                    labels,
                    record_extra={"note": f"{split}{i}"},
                    annotation_extras=[{"visibility": 1.0}] * len(labels),
                )
    return out


def _collate(batch):
    return batch


def _epoch(dataset, workers, seed):
    loader = torch.utils.data.DataLoader(
        dataset,
        batch_size=1,
        num_workers=workers,
        collate_fn=_collate,
        worker_init_fn=worker_init_fn,
        generator=torch.Generator().manual_seed(seed),
        multiprocessing_context="fork" if workers else None,
    )
    return [b[0] for b in loader]


def test_online_wrapper_samples_follow_the_recipe(tmp_path):
    ds = load(_write_dataset(tmp_path / "ds"))
    online = AugmentedSplit(ds["train"], ROOT / "training/augment-paper.yaml", seed=0)
    assert len(online) == 3 and online.mean_rgb is not None  # dataset_mean computed from the split
    sample = online[0]
    assert sample.image.dtype == np.uint8 and sample.boxes.shape[1] == 4
    assert sample.record["file_name"] == ds["train"].images[0]["file_name"]


def test_dataloader_workers_get_different_but_reproducible_streams(tmp_path):
    ds = load(_write_dataset(tmp_path / "ds", n_train=6, same_image=True))
    recipe = {"rotate90": {}, "hide_and_seek": {"fill": [0, 0, 0]}, "crop_and_pad": {}}
    online = AugmentedSplit(ds["train"], recipe, seed=1)
    a = _epoch(online, 2, seed=7)
    b = _epoch(online, 2, seed=7)
    for sa, sb in zip(a, b, strict=True):
        np.testing.assert_array_equal(sa.image, sb.image)
        np.testing.assert_array_equal(sa.boxes, sb.boxes)
    # Items 0 and 1 (the same source image) come from workers 0 and 1: different draws.
    assert a[0].image.shape != a[1].image.shape or not np.array_equal(a[0].image, a[1].image)
    c = _epoch(online, 2, seed=8)
    assert any(not np.array_equal(sa.image, sc.image) for sa, sc in zip(a, c, strict=True))
    # A wrapper around the AugmentedSplit (as training's dataset) is seen through.
    wrapped = _epoch(_Wrapper(online), 2, seed=7)
    for sa, sw in zip(a, wrapped, strict=True):
        np.testing.assert_array_equal(sa.image, sw.image)


class _Wrapper(torch.utils.data.Dataset):
    def __init__(self, source):
        self.source = source

    def __len__(self):
        return len(self.source)

    def __getitem__(self, i):
        return self.source[i]


def test_offline_expansion_cycles_the_four_rotations(tmp_path):
    src = _write_dataset(tmp_path / "ds")
    out = tmp_path / "aug"
    counts = augment_dataset(src, {"rotate90": {}, "boxes": {"min_area": 0}}, out, copies=4, seed=0)
    assert counts == {"train": 12, "val": 1, "test": 1}
    orig, aug = load(src), load(out)
    by_name = {r["file_name"]: i for i, r in enumerate(aug["train"].images)}
    for i, record in enumerate(orig["train"].images):
        image = orig["train"].read_image(i)
        for k in range(4):
            j = by_name[record["file_name"].replace(".png", f"_aug{k}.png")]
            assert aug["train"].images[j]["copy"] == k
            rotated = aug["train"].read_image(j)
            np.testing.assert_array_equal(rotated, np.rot90(image, k))
            boxes, labels = aug["train"].targets(j)
            classes = classify(rotated)
            for box, label in zip(boxes, labels, strict=True):
                np.testing.assert_allclose(box, colour_extent(classes, int(label)), atol=1e-3)
    for split in ("val", "test"):
        assert (out / "images" / orig[split].images[0]["file_name"]).read_bytes() == (
            src / "images" / orig[split].images[0]["file_name"]
        ).read_bytes()
        assert aug[split].images[0]["note"] == orig[split].images[0]["note"]
        assert aug[split].annotations[0]["visibility"] == 1.0
    assert aug.spec.provenance["augment"]["copies"] == 4


def test_offline_same_seed_same_dataset(tmp_path):
    src = _write_dataset(tmp_path / "ds")
    recipe = ROOT / "training/augment-synth.yaml"
    augment_dataset(src, recipe, tmp_path / "a", copies=2, seed=3)
    augment_dataset(src, recipe, tmp_path / "b", copies=2, seed=3)
    for name in ("train", "val", "test"):
        ja = json.loads((tmp_path / "a/annotations" / f"{name}.json").read_text())
        jb = json.loads((tmp_path / "b/annotations" / f"{name}.json").read_text())
        assert ja == jb
    for p in sorted((tmp_path / "a/images").rglob("*.png")):
        assert (
            p.read_bytes()
            == (tmp_path / "b/images" / p.relative_to(tmp_path / "a/images")).read_bytes()
        )


def test_cli_data_augment(tmp_path, cli):
    src = _write_dataset(tmp_path / "ds")
    out = tmp_path / "aug"
    res = cli(
        "data",
        "augment",
        src,
        "--recipe",
        ROOT / "training/augment-paper.yaml",
        "--copies",
        2,
        "--out",
        out,
    )
    assert res.code == 0, res.err
    assert len(load(out)["train"]) == 6
    res = cli(
        "data", "augment", src, "--recipe", ROOT / "training/augment-paper.yaml", "--out", out
    )
    assert res.code == 1 and res.error_lines and "exists" in res.error_lines[0]
    bad = tmp_path / "bad.yaml"
    bad.write_text("rotate90:\n  turns: [1]\n")
    res = cli("data", "augment", src, "--recipe", bad, "--out", tmp_path / "aug2")
    assert (
        res.code == 1
        and "bad.yaml" in res.error_lines[0]
        and "rotate90.turns" in res.error_lines[0]
    )
    assert not (tmp_path / "aug2").exists()


def test_offline_needs_a_train_split(tmp_path):
    from detservo.errors import DetservoError

    src = _write_dataset(tmp_path / "ds", n_train=0)
    with pytest.raises(DetservoError, match="train split"):
        augment_dataset(src, {"rotate90": {}}, tmp_path / "out", copies=1)


def test_build_pipeline_for_split_resolves_the_dataset_mean(tmp_path):
    from detservo.augment import HideAndSeek, build_pipeline_for_split

    ds = load(_write_dataset(tmp_path / "ds", n_train=2))
    pipeline = build_pipeline_for_split(ROOT / "training/augment-paper.yaml", ds["train"])
    hs = next(t for t in pipeline.transforms if isinstance(t, HideAndSeek))
    pixels = np.concatenate([ds["train"].read_image(i).reshape(-1, 3) for i in range(2)])
    np.testing.assert_allclose(hs.fill, pixels.mean(axis=0), atol=1e-9)
