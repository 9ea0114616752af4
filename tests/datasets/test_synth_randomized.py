"""``detservo data synth --config randomized-synth``: exact labels, determinism, config."""

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from detservo.cli import main
from detservo.datasets import load
from detservo.datasets.spec import DatasetSpec
from detservo.datasets.synth import ImageMaker, load_synth_config, synthesize
from detservo.errors import ConfigError
from detservo.resources import shipped
from detservo.scene import World
from detservo.scene.layout import load_layout
from detservo.scene.randomized import GENERIC_CLASSES, RANDOMIZED_CLASSES
from detservo.scene.render import render
from detservo.scene.world import LABEL_CLASSES

SHIPPED = shipped("datasets") / "randomized-synth.yaml"
SMALL_FRAMES = [[160, 120], [120, 160], [200, 152]]


def _small_config(tmp_path: Path, **textures) -> Path:
    """The shipped randomized config with small frames (fast), its spec by absolute path."""
    data = yaml.safe_load(SHIPPED.read_text())
    data["spec"] = str(shipped("datasets") / "randomized.yaml")
    data["randomize"]["camera"]["frames"] = SMALL_FRAMES
    data["randomize"]["textures"].update(textures)
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def maker(tmp_path_factory):
    cfg, _ = load_synth_config(_small_config(tmp_path_factory.mktemp("cfg")))
    layouts = [load_layout(name) for name in cfg.layouts]
    return ImageMaker(cfg, layouts, seed=3)


def _alone_pixels(obj, label_classes, camera, settings) -> tuple[int, bool]:
    """Pixels of ``obj`` rendered with nothing else (in the undistorted canvas), and whether
    that render touches the canvas border."""
    world = World(label_classes)
    parts = [dataclasses.replace(p) for p in obj.primitives]
    world.add(obj.kind, obj.name, obj.T_world_object, obj.size, parts, obj.facing)
    ids = render(world, camera, settings).canvas_ids == 1
    border = ids[0].any() or ids[-1].any() or ids[:, 0].any() or ids[:, -1].any()
    return int(ids.sum()), bool(border)


def test_label_boxes_are_the_instance_masks_boxes_and_every_visible_object_is_labelled(maker):
    spec = DatasetSpec.load(shipped("datasets") / "randomized.yaml")
    floor = maker.cfg.min_visibility
    seen_generic, checked = set(), 0
    for index in range(8):
        _, scene, result, labels = maker.scene(index)
        world, ids = scene.world, result.instance_ids
        by_instance = {lab.instance: lab for lab in labels}
        for lab in labels:
            rows, cols = np.nonzero(ids == lab.instance)
            assert list(lab.box) == [cols.min(), rows.min(), cols.max(), rows.max()]
            assert spec.names[lab.class_id] == lab.object.kind
            seen_generic |= {lab.object.kind} & set(GENERIC_CLASSES)
        counts = np.bincount(result.canvas_ids.ravel(), minlength=len(world.objects) + 1)
        eye = scene.camera.position
        for inst in world.labelled_instances():
            obj = world.objects[inst]
            if counts[inst] == 0 or (
                obj.facing is not None and obj.facing @ (eye - obj.T_world_object[:3, 3]) <= 0
            ):
                continue
            rows, cols = np.nonzero(ids == inst)
            if len(rows) == 0 or np.ptp(rows) < 2 or np.ptp(cols) < 2:
                continue
            alone, touches_border = _alone_pixels(
                obj, world.label_classes, scene.camera, scene.settings
            )
            if touches_border:
                continue
            checked += 1
            if counts[inst] / alone >= floor + 0.1:
                assert inst in by_instance, (index, obj.name, counts[inst] / alone)
            if counts[inst] / alone < floor - 0.1:
                assert inst not in by_instance, (index, obj.name, counts[inst] / alone)
    assert checked >= 5 and seen_generic


def test_same_seed_gives_the_same_bytes_and_another_seed_differs(tmp_path):
    config = _small_config(tmp_path)
    synthesize(tmp_path / "a" / "ds", 4, seed=5, config=config, workers=1, progress=False)
    synthesize(tmp_path / "b" / "ds", 4, seed=5, config=config, workers=2, progress=False)
    synthesize(tmp_path / "c" / "ds", 4, seed=6, config=config, workers=1, progress=False)
    a, b, c = (_files(tmp_path / k / "ds") for k in "abc")
    assert a == b
    jpgs = [k for k in a if k.endswith(".jpg")]
    assert jpgs and all(a[k] != c.get(k) for k in jpgs)


def test_shipped_config_is_selectable_by_name_and_labels_the_randomized_classes(tmp_path):
    cfg, base = load_synth_config("randomized-synth")
    assert cfg.name == "randomized-synth" and cfg.classes == RANDOMIZED_CLASSES
    assert RANDOMIZED_CLASSES[:3] == LABEL_CLASSES
    spec = DatasetSpec.load(base / cfg.spec)
    assert tuple(spec.names) == RANDOMIZED_CLASSES
    assert all(c.width and c.height for c in spec.classes)
    out = tmp_path / "rand"
    assert (
        main(["data", "synth", "--out", str(out), "--n", "3", "--config", "randomized-synth"]) == 0
    )
    ds = load(out)
    assert tuple(ds.class_names) == RANDOMIZED_CLASSES
    for split in ds.splits.values():
        for rec in split.images:
            img = cv2.imread(str(out / "images" / rec["file_name"]))
            assert img.shape[:2] == (rec["height"], rec["width"])


def test_an_unknown_config_name_is_an_error_naming_the_shipped_ones(tmp_path, capsys):
    out = tmp_path / "x"
    assert main(["data", "synth", "--out", str(out), "--n", "1", "--config", "randomised-synth"])
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: randomised-synth") and "randomized-synth" in err
    assert "\n" not in err and not out.exists()


def test_the_rcll_config_has_no_randomize_block():
    cfg, _ = load_synth_config(None)
    assert cfg.randomize is None and cfg.classes == LABEL_CLASSES


def _edited(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(SHIPPED.read_text())
    data["spec"] = str(shipped("datasets") / "randomized.yaml")
    edit(data)
    path = tmp_path / "edited.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_a_misspelt_or_out_of_range_key_is_a_one_line_error_naming_file_and_key(tmp_path, capsys):
    def misspelt(d):
        d["randomize"]["camera"]["fovv"] = [0.5, 1.0]

    path = _edited(tmp_path, misspelt)
    with pytest.raises(ConfigError, match=r"randomize\.camera\.fovv"):
        load_synth_config(path)
    assert main(["data", "synth", "--out", str(tmp_path / "x"), "--n", "1", "--config", str(path)])
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "fovv" in err and str(path) in err and "\n" not in err

    def wide(d):
        d["randomize"]["lights"]["count"] = [0, 3]

    with pytest.raises(ConfigError, match=r"randomize\.lights.*count"):
        load_synth_config(_edited(tmp_path, wide))
    assert not (tmp_path / "x").exists()


def test_a_textures_folder_is_used_for_photo_surfaces_and_a_bad_one_names_itself(tmp_path, capsys):
    missing = tmp_path / "no-such-photos"
    config = _small_config(tmp_path, folder=str(missing))
    assert main(
        ["data", "synth", "--out", str(tmp_path / "x"), "--n", "1", "--config", str(config)]
    )
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and str(missing) in err and "\n" not in err
    assert not (tmp_path / "x").exists()
    photos = tmp_path / "photos"
    photos.mkdir()
    rng = np.random.default_rng(0)
    for k in range(2):
        cv2.imwrite(str(photos / f"p{k}.png"), rng.integers(0, 255, (40, 60, 3), dtype=np.uint8))
    config = _small_config(tmp_path, folder=str(photos), kinds={"photo": 1.0})
    out = tmp_path / "with-photos"
    synthesize(out, 2, seed=1, config=config, workers=1, progress=False)
    record = yaml.safe_load((out / "dataset.yaml").read_text())
    assert record["provenance"]["config"]["randomize"]["textures"]["folder"] == str(photos)
    annotations = json.loads((out / "annotations" / "train.json").read_text())
    assert annotations["images"]
