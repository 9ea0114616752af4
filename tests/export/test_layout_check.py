"""A graph whose inputs or outputs are not its card's layout is refused at load in one line.

The bad graphs are built here with onnx's helper API: tiny graphs carrying a shipped
model's metadata (its card's seal included) and a card whose sha256 is theirs, so every
check before the layout passes (a torchvision-full card is the accurate tier's with that
graph kind, as an R-CNN export has it). Both shipped models load."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.export.card import onnx_metadata, read_card, sha256_file
from detservo.export.runtime import OnnxModel
from detservo.servo.detector import Detector

EXPORT = Path(__file__).resolve().parents[2] / "export"
SSD = EXPORT / "ssdlite-rcll.onnx"  # ssd-raw, 320 x 320, 3 classes
FCOS = EXPORT / "fcos-rcll.onnx"  # points-raw, 640 x 480, 6800 points, 3 classes

F, I64, F64 = "float32", "int64", "float64"


def full_card() -> dict:
    """The accurate tier's card as a torchvision-full export's (NMS in the graph)."""
    card = read_card(FCOS.with_suffix(".json"))
    card["graph"], card["input"]["layout"] = "torchvision-full", "CHW"
    card["postprocess"].update(level_points=None, where="in the graph")
    return card


def build_graph(path: Path, shipped, inputs, outputs, identity: bool = False) -> Path:
    """An ONNX file at ``path`` with ``inputs`` / ``outputs`` [(name, dtype, shape)] and the
    metadata of ``shipped`` (a shipped model's path, or a card), and its card
    (``shipped``'s, with this file's sha256).

    Each output is a constant of its shape, zeros (a named size is 0, so the outputs hold
    no detections), or, with ``identity``, the one output is the input passed through."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    types = {F: TensorProto.FLOAT, I64: TensorProto.INT64, F64: TensorProto.DOUBLE}

    def info(name, dtype, shape):
        return helper.make_tensor_value_info(name, types[dtype], shape)

    if identity:
        nodes = [helper.make_node("Identity", [inputs[0][0]], [outputs[0][0]])]
    else:
        nodes = [
            helper.make_node(
                "Constant",
                [],
                [name],
                value=numpy_helper.from_array(
                    np.zeros([d if isinstance(d, int) else 0 for d in shape], np.dtype(dtype))
                ),
            )
            for name, dtype, shape in outputs
        ]
    graph = helper.make_graph(nodes, "bad", [info(*i) for i in inputs], [info(*o) for o in outputs])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    card = read_card(shipped.with_suffix(".json")) if isinstance(shipped, Path) else shipped
    for key, value in onnx_metadata(card).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(model, str(path))
    card = copy.deepcopy(card)
    card["onnx"], card["sha256"] = path.name, sha256_file(path)
    path.with_suffix(".json").write_text(json.dumps(card))
    return path


SSD_IN = [("images", F, [1, 3, 320, 320])]
SSD_OUT = [("boxes", F, [3234, 4]), ("scores", F, [3234, 3])]
FCOS_IN = [("images", F, [1, 3, 480, 640])]
FCOS_OUT = [("boxes", F, [6800, 4]), ("scores", F, [6800, 3])]
FULL = "full"  # full_card(), built per test
FULL_IN = [("images", F, [3, 480, 640])]
FULL_OUT = [("boxes", F, ["n", 4]), ("labels", I64, ["n"]), ("scores", F, ["n"])]
SSD_LAYOUT = "the card's ssd-raw layout"
FCOS_LAYOUT = "the card's points-raw layout"
FULL_LAYOUT = "the card's torchvision-full layout"

BAD = {
    "identity": (
        SSD,
        SSD_IN,
        [("boxes", F, [1, 3, 320, 320])],
        f"refused: the graph has 1 output (boxes), {SSD_LAYOUT} has 2 (boxes, scores)",
    ),
    "one output too many": (
        SSD,
        SSD_IN,
        [*SSD_OUT, ("extra", F, [1])],
        f"refused: the graph has 3 outputs (boxes, scores, extra), {SSD_LAYOUT} has 2 "
        "(boxes, scores)",
    ),
    "output names": (
        SSD,
        SSD_IN,
        [("boxes", F, [3234, 4]), ("probs", F, [3234, 3])],
        f"refused: the graph's outputs are boxes, probs, {SSD_LAYOUT} names them boxes, scores",
    ),
    "output order": (
        SSD,
        SSD_IN,
        [("scores", F, [3234, 3]), ("boxes", F, [3234, 4])],
        f"refused: the graph's outputs are scores, boxes, {SSD_LAYOUT} names them boxes, scores",
    ),
    "output rank": (
        SSD,
        SSD_IN,
        [("boxes", F, [3234, 4]), ("scores", F, [3234])],
        f"refused: the graph's output scores has rank 1 ([3234]), {SSD_LAYOUT} has rank 2 "
        "([anchors, 3])",
    ),
    "output dtype": (
        SSD,
        SSD_IN,
        [("boxes", F64, [3234, 4]), ("scores", F, [3234, 3])],
        f"refused: the graph's output boxes is float64, {SSD_LAYOUT} says float32",
    ),
    "class count": (
        SSD,
        SSD_IN,
        [("boxes", F, [3234, 4]), ("scores", F, [3234, 5])],
        f"refused: the graph's output scores is [3234, 5], {SSD_LAYOUT} says [anchors, 3]",
    ),
    "box width": (
        SSD,
        SSD_IN,
        [("boxes", F, [3234, 2]), ("scores", F, [3234, 3])],
        f"refused: the graph's output boxes is [3234, 2], {SSD_LAYOUT} says [anchors, 4]",
    ),
    "anchor count": (
        SSD,
        SSD_IN,
        [("boxes", F, [3234, 4]), ("scores", F, [3000, 3])],
        f"refused: the graph's output scores has 3000 anchors, its output boxes 3234 "
        f"({SSD_LAYOUT}: the same number in both)",
    ),
    "input size": (
        SSD,
        [("images", F, [1, 3, 300, 300])],
        SSD_OUT,
        f"refused: the graph's input images is [1, 3, 300, 300], {SSD_LAYOUT} says "
        "[1, 3, 320, 320]",
    ),
    "input size not fixed": (
        SSD,
        [("images", F, [1, 3, "h", "w"])],
        SSD_OUT,
        f"refused: the graph's input images is [1, 3, h, w], {SSD_LAYOUT} says [1, 3, 320, 320]",
    ),
    "input rank": (
        SSD,
        [("images", F, [3, 320, 320])],
        SSD_OUT,
        f"refused: the graph's input images has rank 3 ([3, 320, 320]), {SSD_LAYOUT} has "
        "rank 4 ([1, 3, 320, 320])",
    ),
    "input dtype": (
        SSD,
        [("images", F64, [1, 3, 320, 320])],
        SSD_OUT,
        f"refused: the graph's input images is float64, {SSD_LAYOUT} says float32",
    ),
    "input name": (
        SSD,
        [("input", F, [1, 3, 320, 320])],
        SSD_OUT,
        f"refused: the graph's inputs are input, {SSD_LAYOUT} names them images",
    ),
    "full labels dtype": (
        FULL,
        FULL_IN,
        [("boxes", F, ["n", 4]), ("labels", F, ["n"]), ("scores", F, ["n"])],
        f"refused: the graph's output labels is float32, {FULL_LAYOUT} says int64",
    ),
    "full raw outputs": (
        FULL,
        FULL_IN,
        [("boxes", F, ["n", 4]), ("scores", F, ["n", 3])],
        f"refused: the graph has 2 outputs (boxes, scores), {FULL_LAYOUT} has 3 "
        "(boxes, labels, scores)",
    ),
    "full batched input": (
        FULL,
        [("images", F, [1, 3, 480, 640])],
        FULL_OUT,
        f"refused: the graph's input images has rank 4 ([1, 3, 480, 640]), {FULL_LAYOUT} "
        "has rank 3 ([3, 480, 640])",
    ),
    "full box rank": (
        FULL,
        FULL_IN,
        [("boxes", F, [5]), ("labels", I64, [5]), ("scores", F, [5])],
        f"refused: the graph's output boxes has rank 1 ([5]), {FULL_LAYOUT} has rank 2 "
        "([detections, 4])",
    ),
    "fcos point count": (
        FCOS,
        FCOS_IN,
        [("boxes", F, [6801, 4]), ("scores", F, [6801, 3])],
        f"refused: the graph's output boxes is [6801, 4], {FCOS_LAYOUT} says [6800, 4]",
    ),
    "fcos full outputs": (
        FCOS,
        FCOS_IN,
        FULL_OUT,
        f"refused: the graph has 3 outputs (boxes, labels, scores), {FCOS_LAYOUT} has 2 "
        "(boxes, scores)",
    ),
    "fcos unbatched input": (
        FCOS,
        FULL_IN,
        FCOS_OUT,
        f"refused: the graph's input images has rank 3 ([3, 480, 640]), {FCOS_LAYOUT} "
        "has rank 4 ([1, 3, 480, 640])",
    ),
    "fcos class count": (
        FCOS,
        FCOS_IN,
        [("boxes", F, [6800, 4]), ("scores", F, [6800, 4])],
        f"refused: the graph's output scores is [6800, 4], {FCOS_LAYOUT} says [6800, 3]",
    ),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_graph_that_is_not_its_cards_layout_is_refused_in_one_line(tmp_path, case):
    pytest.importorskip("onnxruntime")
    shipped, inputs, outputs, problem = BAD[case]
    shipped = full_card() if shipped == FULL else shipped
    path = build_graph(tmp_path / "bad.onnx", shipped, inputs, outputs, case == "identity")
    with pytest.raises(DetservoError) as info:
        OnnxModel(path, threads=1)
    assert str(info.value) == f"{path}: {problem}"
    with pytest.raises(DetservoError) as info:  # the robot's loader
        Detector(path, threads=1)
    assert str(info.value) == f"{path}: {problem}"


@pytest.mark.parametrize(
    ("shipped", "inputs", "outputs"),
    [(SSD, SSD_IN, SSD_OUT), (FCOS, FCOS_IN, FCOS_OUT), (FULL, FULL_IN, FULL_OUT)],
)
def test_a_graph_of_the_cards_layout_loads_and_runs(tmp_path, shipped, inputs, outputs):
    """The same construction with the layout right: it loads, and its (empty) outputs
    are read as detections."""
    pytest.importorskip("onnxruntime")
    shipped = full_card() if shipped == FULL else shipped
    path = build_graph(tmp_path / "good.onnx", shipped, inputs, outputs)
    detections = OnnxModel(path, threads=1)(np.zeros((120, 160, 3), np.uint8))
    assert len(detections) == 0 and detections.boxes.shape == (0, 4)


@pytest.mark.parametrize(
    "shipped",
    [
        SSD,
        FCOS,
        EXPORT / "candidates" / "ssdlite-rcll-step8.onnx",
        EXPORT / "candidates" / "dfl-rcll-step8.onnx",
        EXPORT / "candidates" / "dfl-rcll-step9.onnx",
        EXPORT / "candidates" / "dfl-rcll-step10.onnx",
    ],
)
def test_the_shipped_models_load(shipped):
    pytest.importorskip("onnxruntime")
    model = OnnxModel(shipped, threads=1)
    assert model.class_names == [
        c["name"] for c in read_card(shipped.with_suffix(".json"))["classes"]
    ]


def test_predict_refuses_the_identity_graph_in_one_line(tmp_path, cli):
    pytest.importorskip("onnxruntime")
    import cv2

    path = build_graph(tmp_path / "bad.onnx", SSD, SSD_IN, [("boxes", F, [1, 3, 320, 320])], True)
    cv2.imwrite(str(tmp_path / "frame.jpg"), np.zeros((48, 64, 3), np.uint8))
    r = cli("predict", "--model", path, tmp_path / "frame.jpg", "--out", tmp_path / "pred")
    assert r.code == 1
    assert r.error_lines == [
        f"error: {path}: refused: the graph has 1 output (boxes), {SSD_LAYOUT} has 2 "
        "(boxes, scores)"
    ]
    assert "Traceback" not in r.err
