"""ONNX export: the card, the metadata contract, parity with torch, refusals, INT8."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest

from detservo.errors import DetservoError
from detservo.export.card import SEAL_KEY, read_card, robot_fields, sha256_file
from detservo.export.parity import ParityError, compare_detections
from detservo.export.runtime import OnnxModel, RawDetections, batched_nms


def test_export_writes_model_card_and_metadata(exported, ssd_checkpoint):
    path, _ = exported
    m = onnx.load(str(path))
    assert max(o.version for o in m.opset_import if o.domain in ("", "ai.onnx")) >= 17
    meta = {p.key: p.value for p in m.metadata_props}
    assert json.loads(meta["detservo.classes"]) == ["disc", "block", "wedge"]
    assert json.loads(meta["detservo.input_size"]) == [320, 320]
    assert json.loads(meta["detservo.preprocessing"])["colour"] == "RGB"
    assert json.loads(meta[SEAL_KEY]) == robot_fields(read_card(path.with_suffix(".json")))
    dims = [d.dim_value for d in m.graph.input[0].type.tensor_type.shape.dim]
    assert dims == [1, 3, 320, 320]  # fixed input size
    on_disk = json.loads(path.with_suffix(".json").read_text())
    assert on_disk["sha256"] == sha256_file(path)
    assert on_disk["classes"][2] == {"name": "wedge", "width": 0.0585, "height": 0.02}
    assert on_disk["graph"] == "ssd-raw"
    assert on_disk["provenance"]["checkpoint_sha256"] == sha256_file(ssd_checkpoint)
    p = on_disk["parity"]
    assert p["detections_compared"] > 0
    assert p["max_box_diff_px"] <= 1.0 and p["max_score_diff"] <= 1e-3


def test_detector_loads_without_torch_and_finds_boxes(exported):
    path, _ = exported
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'torchvision', 'albumentations', 'pycocotools'):
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
import numpy as np
from detservo.servo.detector import Detector
d = Detector({str(path)!r}, colour='BGR', score_threshold=0.01)
frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
dets = d(frame)
assert dets and all(0 <= v <= 640 for x in dets for v in x.box[::2]), dets[:3]
assert all(0 <= v <= 480 for x in dets for v in x.box[1::2])
assert [c.name for c in d.classes] == ['disc', 'block', 'wedge'] and d.classes[0].width == 0.04
assert not [m for m in sys.modules if m.startswith('torch')]
print('ok', len(dets))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("ok")


def test_wrong_checksum_or_class_list_is_refused(exported):
    path, _ = exported
    card_file = path.with_suffix(".json")
    good = json.loads(card_file.read_text())
    # another class list in the card (checksum still right): the ONNX metadata disagrees
    bad = json.loads(json.dumps(good))
    bad["classes"][0]["name"] = "cone"
    card_file.write_text(json.dumps(bad))
    with pytest.raises(
        DetservoError, match=r'refused: card field classes\[0\]\.name is "cone", the model was '
    ) as info:
        OnnxModel(path)
    assert "\n" not in str(info.value)
    # a changed ONNX file (one byte in the middle): the checksum disagrees
    card_file.write_text(json.dumps(good))
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(DetservoError, match="refused: sha256"):
        OnnxModel(path)
    card_file.unlink()
    with pytest.raises(DetservoError, match="card not found"):
        OnnxModel(path)


def test_detector_frame_colour_and_size(exported):
    from detservo.servo.detector import Detector

    path, _ = exported
    d = Detector(path, colour="BGR", score_threshold=0.01)
    rgb = np.random.default_rng(1).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    from_bgr = d(np.ascontiguousarray(rgb[:, :, ::-1]))
    from_rgb = d(rgb, colour="RGB")
    assert from_bgr == from_rgb and from_bgr
    # a frame twice the size (nearest-neighbour upscale of the same picture) gives boxes at twice the pixels
    big = np.repeat(np.repeat(rgb, 2, axis=0), 2, axis=1)
    small_raw = d.model(rgb, "RGB")
    # the model sees the same 320 x 320 input from both only if the resize agrees; compare the
    # scale mapping directly instead: the postprocess maps input pixels to frame pixels
    out = d.model.postprocess(d.model.run_graph(d.model.preprocess(rgb, "RGB")), big.shape)
    np.testing.assert_allclose(out.boxes, small_raw.boxes * 2)
    with pytest.raises(DetservoError, match="uint8"):
        d(rgb.astype(np.float32))


def test_compare_detections_tolerances():
    a = RawDetections(
        np.array([[10.0, 10, 50, 50], [60, 60, 90, 90]]), np.array([0, 1]), np.array([0.9, 0.5])
    )
    near = RawDetections(a.boxes + 0.5, a.class_ids, a.scores + 5e-4)
    assert compare_detections(a, near, 0.01, 100, "x")[0] == 2
    with pytest.raises(ParityError, match="no ONNX match"):
        compare_detections(
            a,
            RawDetections(a.boxes + np.array([0, 0, 2, 0]), a.class_ids, a.scores),
            0.01,
            100,
            "x",
        )
    with pytest.raises(ParityError):
        compare_detections(a, RawDetections(a.boxes, np.array([0, 2]), a.scores), 0.01, 100, "x")
    # a detection just above the floor may be on one side only
    edge = RawDetections(
        np.vstack([a.boxes, [[0, 0, 5, 5]]]), np.array([0, 1, 2]), np.array([0.9, 0.5, 0.0105])
    )
    assert compare_detections(edge, a, 0.01, 100, "x")[0] == 2


def test_export_fails_loudly_when_onnx_disagrees(exported, ssd_checkpoint, toy_ds, monkeypatch):
    from detservo.export import onnx_export, runtime
    from detservo.export.torch_model import load_torch_model

    real = runtime.OnnxModel.postprocess

    def shifted(self, outputs, shape):
        d = real(self, outputs, shape)
        return RawDetections(d.boxes + 1.5, d.class_ids, d.scores)

    path, card = exported
    model, _ = load_torch_model(ssd_checkpoint)
    frames = onnx_export.sample_frames(toy_ds / "images", n=1)
    # (the same check passed when the fixture exported this model)
    monkeypatch.setattr(runtime.OnnxModel, "postprocess", shifted)
    with pytest.raises(ParityError, match="parity failed: torch detection"):
        onnx_export.check_parity(model, path, card, frames)


def test_batched_nms_matches_torchvision():
    import torch
    from torchvision.ops import batched_nms as tv_batched_nms

    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 100, (300, 2))
    wh = rng.uniform(5, 40, (300, 2))
    boxes = np.hstack([xy, xy + wh])
    scores = rng.uniform(0, 1, 300)
    labels = rng.integers(0, 3, 300)
    ours = batched_nms(boxes, scores, labels, 0.55)
    ref = tv_batched_nms(torch.tensor(boxes), torch.tensor(scores), torch.tensor(labels), 0.55)
    assert ours.tolist() == ref.tolist()


def test_int8_keeps_box_head_float_and_loads(exported, toy_ds):
    from detservo.export.quantize import quantize_export

    path, _ = exported
    card = quantize_export(path, toy_ds / "images", measure_speed=False)
    q = path.with_name("fast-int8.onnx")
    assert card["sha256"] == sha256_file(q)
    m = onnx.load(str(q))
    qnodes = [n for n in m.graph.node if n.op_type == "QuantizeLinear"]
    assert qnodes and all("regression_head" not in n.name for n in qnodes)
    convs = {n.name: n for n in m.graph.node if n.op_type == "Conv"}
    producers = {o: n for n in m.graph.node for o in n.output}
    reg = [n for name, n in convs.items() if "/head/regression_head/" in name]
    assert reg and all(
        producers[n.input[1]].op_type != "DequantizeLinear" if n.input[1] in producers else True
        for n in reg
    )
    backbone = [n for name, n in convs.items() if name.startswith("/backbone/")]
    assert any(
        n.input[1] in producers and producers[n.input[1]].op_type == "DequantizeLinear"
        for n in backbone
    )
    assert card["quantisation"]["calibration"]["images"] == 8
    dets = OnnxModel(q, score_threshold=0.01)(np.zeros((120, 160, 3), np.uint8))
    assert dets.boxes.shape[1] == 4


@pytest.mark.parametrize("fails", ["card", "model"])
def test_int8_on_a_full_disk_leaves_no_model_without_its_card(exported, toy_ds, tmp_path, fails):
    import errno
    import shutil

    from detservo.export import quantize

    path, _ = exported
    folder = tmp_path / "disk"
    folder.mkdir()
    fp32 = folder / path.name
    shutil.copy(path, fp32)
    shutil.copy(path.with_suffix(".json"), folder / path.with_suffix(".json").name)
    full = OSError(errno.ENOSPC, "No space left on device")

    def no_space(*args, **kwargs):
        raise full

    with pytest.MonkeyPatch.context() as mp:
        if fails == "card":
            mp.setattr(quantize, "write_card", no_space)
        else:
            mp.setattr(Path, "replace", no_space)
        with pytest.raises(OSError, match="No space"):
            quantize.quantize_export(fp32, toy_ds / "images", measure_speed=False)
    assert sorted(p.name for p in folder.iterdir()) == sorted([fp32.name, f"{fp32.stem}.json"])


def test_preprocessing_matches_torchvision_resize(exported):
    # the runtime's preprocessing against torch's bilinear resize (half-pixel centres),
    # which torchvision's GeneralizedRCNNTransform / SSD transform apply to x / 255
    import torch

    model = OnnxModel(exported[0], threads=1)
    rgb = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    ref = torch.nn.functional.interpolate(
        torch.from_numpy(rgb).permute(2, 0, 1)[None].float() / 255,
        size=(model.height, model.width),
        mode="bilinear",
        align_corners=False,
    ).numpy()
    ref = ref if model.graph == "ssd-raw" else ref[0]
    for frame, colour in ((rgb, "RGB"), (np.ascontiguousarray(rgb[:, :, ::-1]), "BGR")):
        x = model.preprocess(frame, colour)
        assert x.shape == ref.shape and x.dtype == np.float32 and x.flags.c_contiguous
        assert np.abs(x - ref).max() < 1e-5


def _rcnn_against_torch(checkpoint, onnx_path, score, seed, what):
    """Torch's and the runtime's detections over ``score`` on one seeded 320 x 240 noise
    frame: (the torch model, the runtime's detections, matched count, max box difference)."""
    from detservo.export.torch_model import load_torch_model, torch_detect
    from detservo.training.registry import set_inference_limits

    torch_model, _ = load_torch_model(checkpoint)
    set_inference_limits(torch_model, score, 100)
    runtime = OnnxModel(onnx_path, score_threshold=score)
    frame = np.random.default_rng(seed).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    b = runtime(frame)
    n, box_diff, _ = compare_detections(torch_detect(torch_model, frame), b, score, 100, what)
    return torch_model, b, n, box_diff


@pytest.mark.slow
def test_an_rcnn_exports_with_parity_and_runs_on_any_frame_size(toy_ds, tmp_path):
    """A Faster R-CNN (torchvision's whole graph in ONNX): export checks
    parity on seeded noise frames at the graph's 640 x 480, and the runtime's stretch and
    rescale give torch's detections on a frame of another size (320 x 240)."""
    import torch

    from detservo.export.onnx_export import export_checkpoint
    from detservo.training.registry import build_model

    from .fixtures import TOY_CLASSES, save_toy_checkpoint

    name = "fasterrcnn_mobilenet_v3_large_fpn"
    torch.manual_seed(0)  # torchvision's own init; the export's parity frames are seeded noise
    model = build_model(name, len(TOY_CLASSES), 480)
    checkpoint = save_toy_checkpoint(tmp_path / "weights" / "best.pt", model, name, 480, toy_ds)
    card = export_checkpoint(checkpoint, tmp_path / "frcnn.onnx")
    assert card["graph"] == "torchvision-full"
    assert (card["input"]["width"], card["input"]["height"]) == (640, 480)
    assert card["parity"]["detections_compared"] > 0
    assert card["parity"]["max_box_diff_px"] < 0.01  # same ops: far inside the 1 px tolerance

    _, b, n, box_diff = _rcnn_against_torch(
        checkpoint, tmp_path / "frcnn.onnx", 0.01, 5, "320 x 240 noise frame"
    )
    assert n > 0 and box_diff < 0.01
    assert (
        b.boxes.min() >= 0 and b.boxes[:, [0, 2]].max() <= 320 and b.boxes[:, [1, 3]].max() <= 240
    )
    # its box head is fully connected (Gemm, not Conv): training on from the file is refused
    from detservo.training.onnx_weights import unfold_onnx

    frames = [np.full((480, 640, 3), 90, np.uint8)]
    with pytest.raises(DetservoError, match=r"no value for \d+ parameters") as info:
        unfold_onnx(build_model(name, len(TOY_CLASSES), 480), tmp_path / "frcnn.onnx", frames)
    assert "frcnn.onnx" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.slow
def test_rcnn_export_runs_on_a_frame_where_the_rpn_scores_everything_low(toy_ds, tmp_path):
    """Objectness under torchvision's 0.05 floor for the MobileNetV3 R-CNNs everywhere: with
    that floor the RPN passes no proposal and nothing is detected here (on the accurate
    tier's export, onnxruntime failed on such a test frame: Reshape {0, 16} to {0, -1}, where
    torch returned nothing); the registry's floor of 0 keeps the RPN's top proposals, so
    the graph gives torch's detections."""
    import torch

    from detservo.export.onnx_export import export_checkpoint
    from detservo.training.registry import build_model

    from .fixtures import TOY_CLASSES, save_toy_checkpoint

    name = "fasterrcnn_mobilenet_v3_large_fpn"
    torch.manual_seed(0)
    model = build_model(name, len(TOY_CLASSES), 240)
    with torch.no_grad():
        model.rpn.head.cls_logits.weight.zero_()
        model.rpn.head.cls_logits.bias.fill_(-6.0)  # objectness sigmoid(-6) = 0.0025
    checkpoint = save_toy_checkpoint(tmp_path / "weights" / "best.pt", model, name, 240, toy_ds)
    export_checkpoint(checkpoint, tmp_path / "low.onnx")
    torch_model, _, n, box_diff = _rcnn_against_torch(
        checkpoint, tmp_path / "low.onnx", 0.0, 6, "low-objectness frame"
    )
    assert torch_model.rpn.score_thresh == 0.0
    assert n > 0 and box_diff < 0.01


def test_rcnn_export_keeps_the_proposal_count_it_was_given(toy_ds, tmp_path):
    """``export_checkpoint(..., proposals=N)``: the card records N and the graph matches torch
    run with N proposals (the export's parity check), where the checkpoint's recipe leaves
    torchvision's 1000."""
    import torch

    from detservo.export.onnx_export import export_checkpoint
    from detservo.export.torch_model import load_torch_model
    from detservo.training.registry import build_model, inference_proposals

    from .fixtures import TOY_CLASSES, save_toy_checkpoint

    name = "fasterrcnn_mobilenet_v3_large_fpn"
    torch.manual_seed(0)
    model = build_model(name, len(TOY_CLASSES), 240)
    checkpoint = save_toy_checkpoint(tmp_path / "weights" / "best.pt", model, name, 240, toy_ds)
    assert inference_proposals(load_torch_model(checkpoint)[0]) == 1000
    card = export_checkpoint(checkpoint, tmp_path / "few.onnx", proposals=20)
    assert card["postprocess"]["rpn_proposals"] == 20
    assert card["parity"]["detections_compared"] > 0
    assert card["parity"]["max_box_diff_px"] < 0.01


def test_export_sets_the_robots_score_floor(ssd_checkpoint, exported, tmp_path, cli):
    """``--score-threshold S``: the card's floor, the runtime's default; its detections are
    those of the 0.25 export above S."""
    from detservo.export.runtime import OnnxModel

    out = tmp_path / "floor.onnx"
    r = cli("export", ssd_checkpoint, "--out", out, "--score-threshold", 0.5)
    assert r.code == 0, r.err
    high, base = OnnxModel(out), OnnxModel(exported[0])
    assert high.card["postprocess"]["score_threshold"] == 0.5 == high.score_threshold
    assert base.card["postprocess"]["score_threshold"] == 0.25
    base.score_threshold = 0.01  # untrained: its scores lie far below 0.25
    frame = np.random.default_rng(3).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    everything = base(frame)
    floor = float(np.quantile(everything.scores, 0.5))
    high.score_threshold = floor
    kept = high(frame)
    assert 0 < len(kept) < len(everything)
    np.testing.assert_allclose(kept.scores, everything.scores[everything.scores > floor])
    r = cli("export", ssd_checkpoint, "--out", tmp_path / "bad.onnx", "--score-threshold", 1.5)
    assert r.code == 1 and "--score-threshold must be in [0.001, 0.999]" in r.err
    assert not (tmp_path / "bad.onnx").exists()


def test_a_run_from_an_export_with_a_lineage_appends_its_step(exported, ssd_checkpoint, tmp_path):
    """The card of a model trained on from an export carries the export's lineage and one
    step more, naming the weights (and their sha256), the recipe and the dataset."""
    from detservo.export.onnx_export import export_checkpoint
    from detservo.training.checkpoint import load_checkpoint, save_checkpoint

    source, _ = exported
    card_file = source.with_suffix(".json")
    earlier = json.loads(card_file.read_text())
    earlier["provenance"]["lineage"] = [{"step": 1, "what": "from random weights"}]
    card_file.write_text(json.dumps(earlier))
    ck = load_checkpoint(ssd_checkpoint)
    ck["recipe"]["weights"] = str(source)
    path = tmp_path / "weights" / "best.pt"
    save_checkpoint(path, ck)
    card = export_checkpoint(path, tmp_path / "next.onnx")
    lineage = card["provenance"]["lineage"]
    assert lineage[0] == {"step": 1, "what": "from random weights"}
    step = lineage[1]
    assert step["step"] == 2 and step["weights"] == str(source)
    assert step["weights_sha256"] == earlier["sha256"] and step["checkpoint"] == str(path)
    assert step["dataset"] == ck["spec"]["name"] and step["recipe"]["weights"] == str(source)
    # a run from weights without a lineage, or from a checkpoint, gets none
    assert "lineage" not in export_checkpoint(ssd_checkpoint, tmp_path / "plain.onnx")["provenance"]
