"""The distribution-edge detector through the ``points-raw`` export (random weights, 128 x 96
input): its levels in the card, the file's detections against torch's, and training on
from the file (``train --weights``) rebuilding the network it was exported from."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

NAME = "dfl_mobilenet_v3_large_pan"
INPUT = 96  # shorter side: a 4:3 frame is 128 x 96 (padded to 128 x 96, a multiple of 32)


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def dfl_checkpoint(tmp_path_factory, toy_ds):
    from detservo.datasets.toy import TOY_CLASSES
    from detservo.training.registry import build_model

    from .fixtures import save_toy_checkpoint

    torch.manual_seed(0)
    model = build_model(NAME, len(TOY_CLASSES), INPUT).eval()
    with torch.no_grad():  # spread the untrained head's near-constant outputs
        for q in model.head.parameters():
            q.add_(torch.randn_like(q) * 0.05)
    path = tmp_path_factory.mktemp("dfl") / "weights" / "best.pt"
    return save_toy_checkpoint(path, model, NAME, INPUT, toy_ds)


@pytest.fixture(scope="module")
def dfl_export(tmp_path_factory, dfl_checkpoint):
    from detservo.export.onnx_export import export_checkpoint

    out = tmp_path_factory.mktemp("dfl-export") / "dfl.onnx"
    return out, export_checkpoint(dfl_checkpoint, out)


def test_its_export_is_points_raw_with_its_three_levels(dfl_export):
    _, card = dfl_export
    assert card["graph"] == "points-raw"
    assert (card["input"]["width"], card["input"]["height"]) == (128, 96)
    # strides 8, 16, 32 on 128 x 96
    assert card["postprocess"]["level_points"] == [16 * 12, 8 * 6, 4 * 3]


def test_the_file_detects_what_torch_detects(dfl_export, dfl_checkpoint):
    from detservo.export.onnx_export import PARITY_FLOOR
    from detservo.export.parity import compare_detections
    from detservo.export.runtime import OnnxModel
    from detservo.export.torch_model import load_torch_model, torch_detect
    from detservo.training.registry import set_inference_limits

    path, card = dfl_export
    model, _ = load_torch_model(dfl_checkpoint)
    set_inference_limits(model, PARITY_FLOOR, 100)
    runtime = OnnxModel(path, card=card, score_threshold=PARITY_FLOOR)
    rng = np.random.default_rng(5)
    compared = 0
    for k in range(3):
        frame = rng.integers(0, 256, (96, 128, 3), dtype=np.uint8)
        m, box, score = compare_detections(
            torch_detect(model, frame), runtime(frame), PARITY_FLOOR, 100, where=f"frame {k}"
        )
        compared += m
        assert box < 0.01 and score < 1e-4
    assert compared > 0


def test_training_on_from_its_export_rebuilds_the_network(dfl_export, dfl_checkpoint, toy_ds):
    from detservo.datasets.canonical import load
    from detservo.export.torch_model import load_torch_model
    from detservo.training.init_weights import init_weights
    from detservo.training.registry import build_model
    from tests.training.test_training import recipe

    path, _ = dfl_export
    rebuilt = build_model(NAME, 3, INPUT)
    rec = recipe(model=NAME, input_size=INPUT, weights=str(path), epochs=1)
    note = init_weights(rebuilt, rec, load(toy_ds), explicit_train=False)
    assert "BatchNorm layers unfolded" in note and " 0 re-initialised" in note, note
    original, _ = load_torch_model(dfl_checkpoint)
    rebuilt.eval()
    x = torch.rand(1, 3, 96, 128, generator=torch.Generator().manual_seed(9)) * 2 - 1
    with torch.no_grad():
        ours, theirs = rebuilt.points_outputs(x), original.points_outputs(x)
    torch.testing.assert_close(ours[0], theirs[0], atol=1e-3, rtol=1e-4)
    torch.testing.assert_close(ours[1], theirs[1], atol=1e-5, rtol=1e-4)


def test_its_export_for_other_classes_keeps_features_and_boxes_and_starts_the_class_branches_afresh(
    dfl_export, toy_ds, tmp_path
):
    """A dataset of other classes (same count, other names) with ``other_classes:
    new_head``: every layer of the per-level class branches starts from the fresh model's
    initialisation, never from scores learnt for classes that happen to share an index;
    the box branches and the backbone come from the file."""
    import shutil

    from detservo.datasets.canonical import load
    from detservo.training.init_weights import init_weights
    from detservo.training.registry import build_model
    from tests.training.test_training import recipe

    path, _ = dfl_export
    other = tmp_path / "other"
    shutil.copytree(toy_ds, other)
    spec = other / "dataset.yaml"
    names = load(other).class_names
    text = spec.read_text()
    for n in names:
        text = text.replace(f"name: {n}", f"name: other-{n}")
    spec.write_text(text)
    ds = load(other)
    assert ds.class_names != names and len(ds.class_names) == len(names)
    torch.manual_seed(1)
    model = build_model(NAME, len(names), INPUT)
    fresh = {k: v.clone() for k, v in model.state_dict().items()}
    rec = recipe(model=NAME, input_size=INPUT, weights=str(path), other_classes="new_head")
    init_weights(model, rec, ds, explicit_train=False)
    ours = model.state_dict()
    scores = [k for k in ours if k.startswith("head.classification.") and ours[k].dim() > 1]
    boxes = [k for k in ours if k.startswith("head.regression.") and ours[k].dim() > 1]
    assert scores and boxes
    assert all(torch.equal(ours[k], fresh[k]) for k in scores)
    assert not any(torch.equal(ours[k], fresh[k]) for k in boxes)
