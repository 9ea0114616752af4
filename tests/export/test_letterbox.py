"""Letterbox: a frame of another aspect is padded with grey to the input's, not stretched;
the torch transform, the export's parity and the runtime agree, and boxes come back in the
frame's pixels."""

import json

import numpy as np
import pytest

from detservo.export.letterbox import padded_size


def test_padded_size_by_hand():
    # a 608 x 800 portrait frame into a 384 x 288 input: width to 800 * 4 / 3 = 1066.7 -> 1067
    assert padded_size(800, 608, 288, 384) == (800, 1067)
    # a landscape frame into a portrait input: height to 640 * 4 / 3 = 853.3 -> 854
    assert padded_size(480, 640, 384, 288) == (854, 640)
    # the input's own aspect: nothing to pad
    assert padded_size(480, 640, 288, 384) == (480, 640)
    assert padded_size(100, 100, 320, 320) == (100, 100)


def test_the_transform_pads_with_grey_then_resizes_and_maps_boxes_back():
    torch = pytest.importorskip("torch")
    import torch.nn.functional as F

    from detservo.training.letterbox import is_letterboxed
    from detservo.training.registry import build_model

    model = build_model("ssdlite320_mobilenet_v3_large", 2, 320, letterbox=True)
    assert is_letterboxed(model)
    t = model.transform.eval()
    image = torch.rand(3, 100, 50)  # 50 wide, 100 tall: padded to 100 x 100 at the right
    box = torch.tensor([[10.0, 20.0, 30.0, 40.0]])
    batch, targets = t([image], [{"boxes": box.clone(), "labels": torch.tensor([1])}])
    canvas = torch.full((3, 100, 100), 0.5)
    canvas[:, :, :50] = image
    want = F.interpolate(((canvas - 0.5) / 0.5)[None], size=(320, 320), mode="bilinear")[0]
    torch.testing.assert_close(batch.tensors[0], want)
    torch.testing.assert_close(targets[0]["boxes"], box * 3.2)  # one scale in x and y
    back = t.postprocess([{"boxes": box * 3.2}], batch.image_sizes, [(100, 50)])
    torch.testing.assert_close(back[0]["boxes"], box)
    clipped = t.postprocess(
        [{"boxes": torch.tensor([[160.0, 0.0, 300.0, 320.0]])}], batch.image_sizes, [(100, 50)]
    )
    torch.testing.assert_close(clipped[0]["boxes"], torch.tensor([[50.0, 0.0, 50.0, 100.0]]))


def test_a_letterbox_export_has_parity_on_portrait_frames_and_pads_like_the_hand(toy_ds, tmp_path):
    """A letterboxed SSDlite exported with portrait sample frames: the export's parity check
    (torch against the runtime) passes on them, the card names the letterbox, and the
    runtime's detections on a portrait frame are those of the frame padded by hand."""
    torch = pytest.importorskip("torch")
    import cv2

    from detservo.export.card import LETTERBOX
    from detservo.export.onnx_export import export_checkpoint
    from detservo.export.runtime import OnnxModel
    from detservo.training.checkpoint import load_checkpoint, save_checkpoint
    from detservo.training.registry import build_model

    from .fixtures import SSD, TOY_CLASSES, save_toy_checkpoint

    torch.manual_seed(0)
    model = build_model(SSD, len(TOY_CLASSES), 320, letterbox=True)
    with torch.no_grad():  # spread the untrained scores (as the shared fixture does)
        for q in model.head.parameters():
            q.add_(torch.randn_like(q) * 0.05)
    path = save_toy_checkpoint(tmp_path / "weights" / "best.pt", model, SSD, 320, toy_ds)
    ck = load_checkpoint(path)
    ck["recipe"]["letterbox"] = True
    save_checkpoint(path, ck)
    samples = tmp_path / "samples"
    samples.mkdir()
    rng = np.random.default_rng(0)
    for k in range(3):
        cv2.imwrite(str(samples / f"p{k}.png"), rng.integers(0, 256, (160, 120, 3), np.uint8))
    card = export_checkpoint(path, tmp_path / "lb.onnx", samples=samples)
    assert card["input"]["resize"] == LETTERBOX
    assert card["parity"]["detections_compared"] > 0
    runtime = OnnxModel(tmp_path / "lb.onnx", score_threshold=0.0)
    frame = rng.integers(0, 256, (160, 120, 3), dtype=np.uint8)
    got = runtime(frame)
    padded = np.full((160, 160, 3), 127.5, np.float32)
    padded[:, :120] = frame
    x = cv2.resize(padded, (320, 320), interpolation=cv2.INTER_LINEAR) / np.float32(255)
    outputs = runtime.run_graph(np.ascontiguousarray(x.transpose(2, 0, 1))[None])
    runtime.letterbox = False  # the hand-padded frame is already of the input's aspect
    want = runtime.postprocess(outputs, padded.shape)
    np.testing.assert_allclose(got.boxes, np.clip(want.boxes, 0, [120, 160, 120, 160]), atol=1e-3)
    np.testing.assert_array_equal(got.class_ids, want.class_ids)
    assert json.loads((tmp_path / "lb.json").read_text())["input"]["resize"] == LETTERBOX
