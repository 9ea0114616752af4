"""data merge: the pool holds every source image once, bytes and boxes intact, split by split."""

import numpy as np
import yaml

from detservo.datasets import load
from detservo.datasets.importer import import_dataset
from detservo.datasets.toy import write_toy_darknet


def _second(tmp_path, folder: str = "other", n: int = 6):
    obj = write_toy_darknet(tmp_path / "dark2", n=n, seed=11)
    out = tmp_path / "b" / folder
    import_dataset(obj, "darknet", out, workers=1)
    return out


def _by_name(ds):
    """file name -> (split, bytes path, sorted (label, box) rows)."""
    table = {}
    for split in ds.splits.values():
        for i, rec in enumerate(split.images):
            boxes, labels = split.targets(i)
            rows = sorted(
                zip(labels.tolist(), map(tuple, np.round(boxes, 6).tolist()), strict=True)
            )
            table[rec["file_name"]] = (split.name, split.image_path(i), rows)
    return table


def test_merge_pools_splits_and_keeps_every_image(canonical, tmp_path, cli):
    second = _second(tmp_path, folder="canonical")  # same folder name as the first source
    out = tmp_path / "pool"
    r = cli("data", "merge", canonical, second, "--out", out)
    assert r.code == 0, r.err
    a, b, pool = load(canonical), load(second), load(out)
    assert set(pool.splits) == set(a.splits) | set(b.splits)
    for name, split in pool.splits.items():
        want = sum(len(ds.splits[name]) for ds in (a, b) if name in ds.splits)
        assert len(split) == want, name
    merged = _by_name(pool)
    for folder, src in (("1-canonical", a), ("2-canonical", b)):
        for file_name, (split, path, rows) in _by_name(src).items():
            m_split, m_path, m_rows = merged.pop(f"{folder}/{file_name}")
            assert m_split == split and m_rows == rows
            assert m_path.read_bytes() == path.read_bytes()
    assert not merged  # nothing that came from neither source
    image_ids = [r["id"] for s in pool.splits.values() for r in s.images]
    ann_ids = [x["id"] for s in pool.splits.values() for x in s.annotations]
    assert len(set(image_ids)) == len(image_ids) and len(set(ann_ids)) == len(ann_ids)
    assert cli("data", "validate", out).code == 0
    prov = yaml.safe_load((out / "dataset.yaml").read_text())["provenance"]
    assert [s["folder"] for s in prov["sources"]] == ["1-canonical", "2-canonical"]
    assert prov["sources"][1]["images"] == {k: len(v) for k, v in b.splits.items()}


def test_merge_refuses_datasets_whose_classes_differ(canonical, tmp_path, cli):
    second = _second(tmp_path)
    spec_path = second / "dataset.yaml"
    spec = yaml.safe_load(spec_path.read_text())
    spec["classes"][0]["width"] = 0.04  # same names, but a physical size the first lacks
    spec_path.write_text(yaml.safe_dump(spec))
    out = tmp_path / "pool"
    r = cli("data", "merge", canonical, second, "--out", out)
    assert r.code == 1
    assert len(r.error_lines) == 1 and str(spec_path) in r.err and "is not one of" in r.err
    assert not out.exists()


def test_merge_maps_a_source_of_fewer_classes_by_name(canonical, tmp_path, cli):
    """A source whose classes are some of the first's, in another order, keeps every box
    on the class of the same name."""
    first_names = load(canonical).class_names
    second = _second(tmp_path)
    spec_path = second / "dataset.yaml"
    spec = yaml.safe_load(spec_path.read_text())
    assert [c["name"] for c in spec["classes"]] == first_names and len(first_names) >= 2
    # the second source as if it labelled only the first two classes, listed swapped
    spec["classes"] = [spec["classes"][1], spec["classes"][0]]
    spec_path.write_text(yaml.safe_dump(spec))
    src = load(second)
    keep_rows = {}
    for split in src.splits.values():
        for i, rec in enumerate(split.images):
            boxes, labels = split.targets(i)
            if labels.size and labels.max() > 1:
                continue
            keep_rows[rec["file_name"]] = sorted(
                (src.class_names[k], tuple(b))
                for k, b in zip(labels.tolist(), np.round(boxes, 6).tolist(), strict=True)
            )
    # drop the images with boxes of classes the edited spec no longer has
    import json

    for name in ("train", "val", "test"):
        path = second / "annotations" / f"{name}.json"
        if not path.exists():
            continue
        coco = json.loads(path.read_text())
        files = {r["id"]: r["file_name"] for r in coco["images"]}
        coco["images"] = [r for r in coco["images"] if r["file_name"] in keep_rows]
        kept = {r["id"] for r in coco["images"]}
        coco["annotations"] = [a for a in coco["annotations"] if a["image_id"] in kept]
        coco["categories"] = [
            {**coco["categories"][k], "name": c["name"]} for k, c in enumerate(spec["classes"])
        ]
        path.write_text(json.dumps(coco))
        assert all(files[a["image_id"]] in keep_rows for a in coco["annotations"])
    assert keep_rows
    out = tmp_path / "pool"
    r = cli("data", "merge", canonical, second, "--out", out)
    assert r.code == 0, r.err
    pool = load(out)
    assert pool.class_names == first_names
    got = {}
    for split in pool.splits.values():
        for i, rec in enumerate(split.images):
            if rec["file_name"].startswith("other/"):
                boxes, labels = split.targets(i)
                got[rec["file_name"][len("other/") :]] = sorted(
                    (first_names[k], tuple(b))
                    for k, b in zip(labels.tolist(), np.round(boxes, 6).tolist(), strict=True)
                )
    assert got == keep_rows
    assert cli("data", "validate", out).code == 0


def test_merge_refuses_a_source_twice_and_an_existing_output(canonical, tmp_path, cli):
    r = cli("data", "merge", canonical, canonical, "--out", tmp_path / "pool")
    assert r.code == 1 and "dataset given twice" in r.err
    second = _second(tmp_path)
    r = cli("data", "merge", canonical, second, "--out", second)
    assert r.error_lines == [
        f"error: {second}: the output is the input {second}; write it elsewhere "
        "(beside the input is fine)"
    ]
    (tmp_path / "taken").mkdir()
    r = cli("data", "merge", canonical, second, "--out", tmp_path / "taken")
    assert r.code == 1 and "output exists" in r.err
    assert cli("data", "merge", canonical, "--out", tmp_path / "x").code == 1


def test_source_folders_are_the_folder_names_unless_two_clash():
    from pathlib import Path

    from detservo.datasets.merge import source_folders

    assert source_folders([Path("a/x"), Path("b/y")]) == ["x", "y"]
    assert source_folders([Path("a/x"), Path("b/x"), Path("y")]) == ["1-x", "2-x", "y"]
