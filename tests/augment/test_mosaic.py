"""Mosaic: every kept box lies on its object's pixels, seams drop slivers, and the
training data uses it only where the recipe says."""

import numpy as np
import pytest

from detservo.augment.mosaic import Tile, mosaic, regions


class FixedDraws:
    """A generator whose ``integers`` returns given values in turn (centre, then offsets)."""

    def __init__(self, values):
        self.values = list(values)

    def integers(self, low, high):
        value = self.values.pop(0)
        assert low <= value < high
        return value


def _tile(k: int, boxes) -> Tile:
    """A 64 x 48 frame of grey k * 10 with each box filled in colour (k, index, 200)."""
    image = np.full((48, 64, 3), k * 10, np.uint8)
    for i, (x0, y0, x1, y1) in enumerate(boxes):
        image[y0:y1, x0:x1] = (k + 1, i + 1, 200)
    return Tile(image, np.array(boxes, np.float64).reshape(-1, 4), np.full(len(boxes), k))


def test_the_regions_tile_the_canvas():
    rs = regions(64, 48, (20, 30))
    cover = np.zeros((48, 64), int)
    for x0, y0, x1, y1 in rs:
        cover[y0:y1, x0:x1] += 1
    assert (cover == 1).all()


def test_every_kept_box_is_where_its_object_went():
    """Centre (32, 24), so each region is 32 x 24. By hand: frame 0's window at (20, 18)
    moves its box (30, 20)-(50, 40) to (10, 2)-(30, 22) and pushes (2, 2)-(10, 8) out;
    frame 1's at (0, 0) into region 1 cuts (5, 5)-(25, 30) to (37, 5)-(57, 24) (76 %);
    frame 2's at (30, 8) into region 2 cuts (40, 10)-(60, 44) to (10, 26)-(30, 48) (65 %);
    frame 3's whole-frame box keeps 25 % < 30 %: dropped. Each kept box's pixels are all
    its object's colour."""
    tiles = [
        _tile(0, [(30, 20, 50, 40), (2, 2, 10, 8)]),
        _tile(1, [(5, 5, 25, 30)]),
        _tile(2, [(40, 10, 60, 44)]),
        _tile(3, [(0, 0, 64, 48)]),
    ]
    draws = FixedDraws([32, 24, 20, 18, 0, 0, 30, 8, 10, 10])
    out = mosaic(tiles, draws, min_visibility=0.3)
    np.testing.assert_allclose(out.boxes, [[10, 2, 30, 22], [37, 5, 57, 24], [10, 26, 30, 48]])
    assert out.labels.tolist() == [0, 1, 2]
    for box, label in zip(out.boxes.astype(int), out.labels, strict=True):
        x0, y0, x1, y1 = box
        patch = out.image[y0:y1, x0:x1]
        assert (patch[..., 0] == label + 1).all() and (patch[..., 2] == 200).all()


def test_a_box_the_seam_cuts_to_a_sliver_is_dropped():
    """Frame 0's box (20, 10)-(40, 20) in region 0 of width 22 (centre x 22, offset 0):
    22 - 20 = 2 of its 20 px columns stay (10 %) -> dropped at min_visibility 0.3, kept at 0.05."""
    tiles = [_tile(0, [(20, 10, 40, 20)])] + [_tile(k, []) for k in (1, 2, 3)]
    values = [22, 24, 0, 0, 0, 0, 0, 0, 0, 0]
    strict = mosaic(tiles, FixedDraws(values), min_visibility=0.3)
    loose = mosaic(tiles, FixedDraws(values), min_visibility=0.05)
    assert len(strict.boxes) == 0
    np.testing.assert_allclose(loose.boxes, [[20, 10, 22, 20]])


def test_a_frame_of_another_size_is_resized_with_its_boxes():
    big = Tile(np.zeros((96, 128, 3), np.uint8), np.array([[0.0, 0.0, 128.0, 96.0]]), np.array([1]))
    tiles = [_tile(0, [])] + [big] + [_tile(k, []) for k in (2, 3)]
    out = mosaic(tiles, FixedDraws([32, 24, 0, 0, 32, 0, 0, 0, 0, 0]), min_visibility=0.1)
    # region 1 is [32, 64) x [0, 24): the whole-frame box, resized to 64 x 48, fills it
    np.testing.assert_allclose(out.boxes, [[32, 0, 64, 24]])
    assert out.image.shape == (48, 64, 3)


def test_the_training_data_makes_mosaics_only_before_the_last_epochs(tmp_path):
    from detservo.datasets.canonical import load
    from detservo.datasets.importer import import_dataset
    from detservo.datasets.toy import write_toy_darknet
    from detservo.training.data import BATCHNORM_PASS, TRAINING_PASS, DetectionDataset
    from detservo.training.recipe import MosaicConfig

    obj = write_toy_darknet(tmp_path / "src", n=4, seed=3, size=(128, 96), val_fraction=0.25)
    import_dataset(obj, "darknet", tmp_path / "ds", workers=1)
    split = load(tmp_path / "ds")["train"]
    data = DetectionDataset(split, None, 0, MosaicConfig(p=1.0, off_epochs=1), epochs=3)
    plain = DetectionDataset(split, None, 0)
    data.set_pass(1, TRAINING_PASS)
    first, again = data[0], data[0]
    assert (first[0] == again[0]).all()  # the same pass, the same mosaic
    assert not (first[0] == plain[0][0]).all()
    for epoch, kind in ((2, TRAINING_PASS), (0, BATCHNORM_PASS)):
        data.set_pass(epoch, kind)
        assert (data[0][0] == plain[0][0]).all()
        assert (data[0][1]["boxes"] == plain[0][1]["boxes"]).all()


def test_mosaic_settings_out_of_range_are_refused():
    from detservo.training.recipe import MosaicConfig

    with pytest.raises(ValueError, match="mosaic p"):
        MosaicConfig(p=1.5)
