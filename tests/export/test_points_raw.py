"""The ``points-raw`` export of an anchor-free head (FCOS-lite, random weights, 128 x 96
input): every point's box and scores against torchvision's own decoding of the head
outputs, the robot-side postprocessing against ``FCOS.postprocess_detections``, the
detections against the torch model's, the card, the layout check, and training on from
the export (``train --weights``)."""

import copy
import json

import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.export.card import validate_card
from detservo.export.parity import compare_detections
from detservo.export.runtime import OnnxModel, nms, points_postprocess

torch = pytest.importorskip("torch")

LITE = "fcoslite_mobilenet_v3_large_fpn"
INPUT = 96  # shorter side: a 4:3 frame becomes 128 x 96, padded to 128 x 128
LEVELS = [16 * 16, 8 * 8, 4 * 4, 2 * 2]  # strides 8, 16, 32, 64 on the padded 128 x 128


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """One thread: the host's two cores are shared, and two torch threads competing with
    another process run many times slower."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _toy_fcos():
    from detservo.datasets.toy import TOY_CLASSES
    from detservo.training.registry import build_model

    torch.manual_seed(0)
    model = build_model(LITE, len(TOY_CLASSES), INPUT).eval()
    with torch.no_grad():  # spread the untrained head's near-constant outputs
        for q in model.head.parameters():
            q.add_(torch.randn_like(q) * 0.05)
        # torchvision's label 0 (background), which training holds at score 0 everywhere
        model.head.classification_head.cls_logits.bias[0] = -20.0
    return model


@pytest.fixture(scope="module")
def fcos_checkpoint(tmp_path_factory, toy_ds):
    from .fixtures import save_toy_checkpoint

    path = tmp_path_factory.mktemp("fcos") / "weights" / "best.pt"
    return save_toy_checkpoint(path, _toy_fcos(), LITE, INPUT, toy_ds)


@pytest.fixture(scope="module")
def points_export(tmp_path_factory, fcos_checkpoint):
    """The toy checkpoint exported (parity on seeded noise frames at 128 x 96)."""
    from detservo.export.onnx_export import export_checkpoint

    out = tmp_path_factory.mktemp("points") / "lite.onnx"
    return out, export_checkpoint(fcos_checkpoint, out)


def _torch_model(checkpoint, floor=0.01):
    from detservo.export.torch_model import load_torch_model
    from detservo.training.registry import set_inference_limits

    model, _ = load_torch_model(checkpoint)
    set_inference_limits(model, floor, 100)
    return model


def _noise(seed, size=(128, 96)):
    w, h = size
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_the_card_says_points_raw_and_its_levels(points_export):
    path, card = points_export
    assert json.loads(path.with_suffix(".json").read_text()) == card
    assert card["graph"] == "points-raw" and card["model_name"] == LITE
    assert (card["input"]["width"], card["input"]["height"]) == (128, 96)
    assert card["input"]["layout"] == "NCHW"
    post = card["postprocess"]
    assert post["level_points"] == LEVELS
    assert post["where"] == "numpy (detservo.export.runtime)"
    assert (post["nms_iou"], post["topk_candidates"]) == (0.6, 1000)  # torchvision FCOS's
    assert "inferences/s" in card["graph_choice"]
    assert card["parity"]["detections_compared"] > 0
    assert card["parity"]["max_box_diff_px"] < 0.01


def test_every_point_is_torchvisions_own_decoding(points_export, fcos_checkpoint):
    """The graph's boxes and scores against torchvision's path: its transform (which pads
    to the size_divisible), the head, the anchor generator's points, BoxLinearCoder,
    the clip to the unpadded image, sqrt(sigmoid(class) sigmoid(centre-ness))."""
    from torchvision.ops import boxes as box_ops

    from detservo.export.torch_model import frame_tensor

    path, _ = points_export
    model = _torch_model(fcos_checkpoint)
    runtime = OnnxModel(path, threads=1)
    frame = _noise(3)
    boxes, scores = runtime.run_graph(runtime.preprocess(frame))
    with torch.no_grad():
        images, _ = model.transform([frame_tensor(frame)])
        assert tuple(images.tensors.shape[-2:]) == (128, 128)
        feats = list(model.backbone(images.tensors).values())
        head = model.head(feats)
        points = model.anchor_generator(images, feats)[0]
        ref_boxes = model.box_coder.decode(head["bbox_regression"][0], points)
        ref_boxes = box_ops.clip_boxes_to_image(ref_boxes, images.image_sizes[0])
        ref_scores = torch.sqrt(
            torch.sigmoid(head["cls_logits"][0]) * torch.sigmoid(head["bbox_ctrness"][0])
        )[:, 1:]
    assert [f.shape[-2] * f.shape[-1] for f in feats] == LEVELS
    assert boxes.shape == (sum(LEVELS), 4) and scores.shape == (sum(LEVELS), 3)
    assert np.abs(boxes - ref_boxes.numpy()).max() < 1e-3
    assert np.abs(scores - ref_scores.numpy()).max() < 1e-5
    assert boxes[:, [1, 3]].max() <= 96  # clipped to the image, not to the padding


def test_the_detections_are_the_torch_models_on_any_frame_size(points_export, fcos_checkpoint):
    path, _ = points_export
    model = _torch_model(fcos_checkpoint)
    from detservo.export.torch_model import torch_detect

    runtime = OnnxModel(path, threads=1, score_threshold=0.01)
    for seed, size in ((5, (128, 96)), (6, (160, 120))):
        frame = _noise(seed, size)
        a, b = torch_detect(model, frame), runtime(frame)
        n, box, score = compare_detections(a, b, 0.01, 100, f"noise frame {size}")
        assert n == len(a) == len(b) == 100
        assert box < 0.01 and score < 1e-5


def _fcos_postprocess_case(seed):
    """Head outputs of two levels (6 and 3 points, 3 classes + background) on given
    reference boxes, some boxes empty (zero regression): what torchvision's
    ``postprocess_detections`` takes, and the decoded, clipped boxes and scores."""
    from torchvision.models.detection._utils import BoxLinearCoder
    from torchvision.ops import boxes as box_ops

    g = torch.Generator().manual_seed(seed)
    sides = torch.tensor([8.0] * 6 + [16.0] * 3)
    centres = torch.rand(9, 2, generator=g) * 40
    points = torch.cat([centres - sides[:, None] / 2, centres + sides[:, None] / 2], 1)
    regression = torch.rand(9, 4, generator=g) * 2
    regression[[1, 2], 1:4:2] = 0.0  # two boxes of zero height
    logits = torch.randn(9, 4, generator=g) * 2
    logits[:, 0] = -20.0
    ctr = torch.randn(9, 1, generator=g)
    head = {"cls_logits": logits, "bbox_regression": regression, "bbox_ctrness": ctr}
    split = {k: [level[None] for level in v.split([6, 3])] for k, v in head.items()}
    boxes = BoxLinearCoder(normalize_by_size=True).decode(regression, points)
    boxes = box_ops.clip_boxes_to_image(boxes, (36, 44))
    scores = torch.sqrt(torch.sigmoid(logits) * torch.sigmoid(ctr))[:, 1:]
    return split, list(points.split([6, 3])), boxes.numpy(), scores.numpy()


@pytest.mark.parametrize("seed", range(4))
def test_points_postprocess_is_fcos_postprocess_detections(seed):
    """Per level the top 4 (point, class) pairs over the floor, then per-class NMS and
    the cap, as torchvision's FCOS does it on the same head outputs (the top-k over a
    level's pairs, not per class; empty boxes suppress nothing and are not suppressed)."""
    model = _toy_fcos()
    model.score_thresh, model.topk_candidates = 0.3, 4
    model.nms_thresh, model.detections_per_img = 0.3, 5
    split, points, boxes, scores = _fcos_postprocess_case(seed)
    with torch.no_grad():
        ref = model.postprocess_detections(split, [points], [(36, 44)])[0]
    got = points_postprocess(boxes, scores, [6, 3], 0.3, 0.3, 4, 5)
    order = np.argsort(-ref["scores"].numpy(), kind="stable")
    np.testing.assert_allclose(got[0], ref["boxes"].numpy()[order], atol=1e-5)
    np.testing.assert_array_equal(got[1], ref["labels"].numpy()[order] - 1)
    np.testing.assert_allclose(got[2], ref["scores"].numpy()[order], atol=1e-6)


def test_nms_keeps_empty_boxes_as_torchvision_does():
    """Two boxes of zero height (a point's box clipped at the image edge) overlap nothing:
    torchvision keeps both (IoU 0 / 0), OpenCV's NMSBoxes alone counts them the same."""
    from torchvision.ops import nms as tv_nms

    boxes = np.array(
        [[10, 20, 30, 20], [12, 20, 31, 20], [0, 0, 10, 10], [1, 1, 10, 10], [5, 5, 5, 9]],
        dtype=np.float64,
    )
    scores = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    ref = tv_nms(torch.from_numpy(boxes), torch.from_numpy(scores), 0.5).numpy()
    assert ref.tolist() == [0, 1, 2, 4]
    assert nms(boxes, scores, 0.5).tolist() == ref.tolist()


def _card(points_export):
    return copy.deepcopy(points_export[1])


def test_the_card_needs_its_level_points(points_export):
    card = _card(points_export)
    for bad in (None, [], [256, 0], [256.0, 64]):
        card["postprocess"]["level_points"] = bad
        with pytest.raises(DetservoError, match=r"postprocess\.level_points must be a non-empty"):
            validate_card(card, "lite.json")
    card = _card(points_export)
    card["graph"], card["input"]["layout"] = "ssd-raw", "NCHW"
    with pytest.raises(DetservoError, match="level_points must be null for graph ssd-raw"):
        validate_card(card, "lite.json")


def test_the_layout_check_refuses_a_card_of_other_levels(points_export, tmp_path):
    """A points-raw graph's point count is fixed in the file: a card whose levels sum to
    another count is refused at load, naming the output."""
    from detservo.export.card import check_contract
    from detservo.export.layout import check_layout

    path, _ = points_export
    runtime = OnnxModel(path, threads=1)
    inputs, outputs = runtime.session.get_inputs(), runtime.session.get_outputs()
    assert [tuple(o.shape) for o in outputs] == [(340, 4), (340, 3)]
    other = _card(points_export)
    other["postprocess"]["level_points"] = [256, 64, 16, 5]
    with pytest.raises(DetservoError) as info:
        check_layout(other, inputs, outputs, path)
    assert str(info.value) == (
        f"{path}: refused: the graph's output boxes is [340, 4], the card's points-raw "
        "layout says [341, 4]"
    )
    full = _card(points_export)  # the same graph under a torchvision-full card
    full["graph"], full["input"]["layout"] = "torchvision-full", "CHW"
    with pytest.raises(DetservoError, match="the card's torchvision-full layout has 3"):
        check_layout(full, inputs, outputs, path)
    meta = runtime.session.get_modelmeta().custom_metadata_map
    with pytest.raises(DetservoError, match=r"refused: card field postprocess\.level_points"):
        check_contract(other, path, meta, inputs, outputs, path)


def test_training_on_from_the_export_reproduces_it(points_export, fcos_checkpoint, toy_ds):
    """``train --weights lite.onnx``: the whole model rebuilt from the points-raw graph
    (BatchNorm unfolded on the training frames), held to the file's boxes and scores,
    and its head computes what the checkpoint's does on an input it was not fitted on."""
    from detservo.datasets.canonical import load
    from detservo.training.init_weights import init_weights
    from detservo.training.registry import build_model
    from tests.training.test_training import recipe

    path, _ = points_export
    rebuilt = build_model(LITE, 3, INPUT)
    rec = recipe(model=LITE, input_size=INPUT, weights=str(path), epochs=1)
    note = init_weights(rebuilt, rec, load(toy_ds), explicit_train=False)
    assert "BatchNorm layers unfolded" in note and " 0 re-initialised" in note, note
    original = _torch_model(fcos_checkpoint)
    rebuilt.eval()
    x = torch.rand(1, 3, 96, 128, generator=torch.Generator().manual_seed(9)) * 2 - 1
    with torch.no_grad():
        heads = [m.head(list(m.backbone(x).values())) for m in (original, rebuilt)]
    for key in ("cls_logits", "bbox_regression", "bbox_ctrness"):
        torch.testing.assert_close(heads[1][key], heads[0][key], atol=1e-4, rtol=1e-4)
    # the loader's own check, against every point of the file's outputs
    from detservo.training.onnx_weights import unfold_onnx

    split = load(toy_ds)["train"]
    report = unfold_onnx(build_model(LITE, 3, INPUT), path, [split.read_image(0)])
    assert report.max_box_diff_px <= 0.05 and report.max_score_diff <= 1e-4
    assert report.batchnorms > 0 and report.convolutions > report.batchnorms


def test_a_model_with_points_outputs_goes_through_the_same_graph(fcos_checkpoint):
    """The generic hook: a model's own ``points_outputs`` replaces the FCOS path, and the
    graph pads, calls it and clips exactly as for FCOS."""
    from detservo.export.graph import FCOSPoints, PointsRawGraph, is_points, padded_size

    model = _torch_model(fcos_checkpoint)
    fcos = PointsRawGraph(model, 96, 128)
    calls = []

    class Hooked(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.transform = model.transform
            self.inner = FCOSPoints(model, *padded_size(model, 96, 128))

        def points_outputs(self, x):
            calls.append(tuple(x.shape))
            return self.inner(x)

    hooked = Hooked()
    assert is_points(hooked)
    graph = PointsRawGraph(hooked, 96, 128)
    assert graph.level_points == fcos.level_points == LEVELS
    x = torch.rand(1, 3, 96, 128, generator=torch.Generator().manual_seed(2))
    with torch.no_grad():
        a, b = fcos(x), graph(x)
    assert calls[-1] == (1, 3, 128, 128)
    for u, v in zip(a, b, strict=True):
        torch.testing.assert_close(u, v)


def test_int8_quantises_a_points_raw_backbone_and_keeps_its_layout(points_export, toy_ds, tmp_path):
    """The backbone and pyramid in INT8 (QDQ), the head and the decoding in float; the
    INT8 file loads under its card (same layout, same levels) and detects."""
    import shutil

    from detservo.export.quantize import quantize_export

    src, card = points_export
    path = tmp_path / src.name
    shutil.copy(src, path)
    shutil.copy(src.with_suffix(".json"), path.with_suffix(".json"))
    int8 = quantize_export(path, toy_ds / "images", threads=1, measure_speed=False)
    assert int8["graph"] == "points-raw"
    assert int8["postprocess"]["level_points"] == card["postprocess"]["level_points"]
    assert int8["quantisation"]["quantised_nodes"] > 0
    assert int8["quantisation"]["kept_float"].startswith("head")
    model = OnnxModel(tmp_path / "lite-int8.onnx", threads=1, score_threshold=0.01)
    assert len(model(_noise(5))) > 0


def test_an_fcos_that_scores_background_exports_without_it(toy_ds, tmp_path):
    """A barely trained FCOS scores torchvision's background label 0 over the floor (torch
    detections of class -1): the graph has no such column, the export's parity holds it
    to the torch model without that column, and no detection is of class -1."""
    from detservo.export.graph import without_background
    from detservo.export.onnx_export import export_checkpoint
    from detservo.export.torch_model import torch_detect

    from .fixtures import save_toy_checkpoint

    model = _toy_fcos()
    with torch.no_grad():
        model.head.classification_head.cls_logits.bias[0] = 2.0
    checkpoint = save_toy_checkpoint(tmp_path / "w" / "best.pt", model, LITE, INPUT, toy_ds)
    card = export_checkpoint(checkpoint, tmp_path / "bg.onnx")
    assert card["parity"]["detections_compared"] > 0
    torch_model = _torch_model(checkpoint)
    frame = _noise(7)
    assert (torch_detect(torch_model, frame).class_ids == -1).any()
    with without_background(torch_model):
        a = torch_detect(torch_model, frame)
    b = OnnxModel(tmp_path / "bg.onnx", threads=1, score_threshold=0.01)(frame)
    assert not (a.class_ids == -1).any() and not (b.class_ids == -1).any()
    n, _, _ = compare_detections(a, b, 0.01, 100, "noise frame")
    assert n == len(b) > 0
    assert (torch_detect(torch_model, frame).class_ids == -1).any()  # the hook is gone
