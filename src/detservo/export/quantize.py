"""Static INT8 quantisation (onnxruntime, QDQ) of an exported model, calibrated on images.

Quantised: the convolutional backbone and the classification head (SSD) or the
backbone and FPN (points-raw and torchvision-full graphs); weights per channel (int8), activations
uint8 with MinMax ranges from the calibration frames, preprocessed exactly as the
runtime does. Kept in float: the box regression head, the anchor decoding, softmax,
and (R-CNN) the RPN, RoI heads and NMS, because box coordinates need more than 8 bits
(a 320-pixel range at 8 bits is over 1 px per step).

Writes ``NAME-int8.onnx`` and its card (a copy of the fp32 card with its own sha256 and
a ``quantisation`` block: calibration images, what stayed float, and the fp32 vs int8
inferences/s at ``threads``).
"""

from __future__ import annotations

import copy
import tempfile
from pathlib import Path

import numpy as np

from detservo.errors import DetservoError
from detservo.export.card import card_path, sha256_file, write_card

QUANTISED_PREFIXES = {
    "ssd-raw": ("/backbone/", "/head/classification_head/"),
    "points-raw": ("/backbone/",),
    "torchvision-full": ("/model/backbone/",),
}
KEPT_FLOAT = {
    "ssd-raw": "box regression head, anchor decoding, softmax",
    "points-raw": "head (class, box and centre-ness towers), point decoding, scores",
    "torchvision-full": "RPN, RoI heads, box decoding, NMS",
}
CALIB_MAX_IMAGES = 64


class _Reader:
    """onnxruntime CalibrationDataReader over preprocessed frames."""

    def __init__(self, input_name: str, inputs: list[np.ndarray]):
        self.input_name = input_name
        self.inputs = iter(inputs)

    def get_next(self):
        x = next(self.inputs, None)
        return None if x is None else {self.input_name: x}


def int8_path(onnx_path: Path) -> Path:
    return onnx_path.with_name(f"{onnx_path.stem}-int8.onnx")


def quantize_export(
    onnx_path: str | Path, calib: str | Path, threads: int = 2, measure_speed: bool = True
) -> dict:
    """Quantise ``onnx_path`` (fp32, with its card) using the images under ``calib``."""
    import onnx
    import onnxruntime as ort
    from onnxruntime.quantization import CalibrationMethod, QuantFormat, QuantType, quantize_static

    from detservo.export.card import onnx_metadata
    from detservo.export.onnx_export import add_metadata, list_images
    from detservo.export.runtime import OnnxModel

    onnx_path = Path(onnx_path)
    fp32 = OnnxModel(onnx_path, threads=threads)
    frames = [img for _, img in list_images(calib, limit=CALIB_MAX_IMAGES)]
    inputs = [fp32.preprocess(f, "RGB") for f in frames]
    graph = fp32.card["graph"]
    nodes = [
        n.name
        for n in onnx.load(str(onnx_path)).graph.node
        if n.name.startswith(QUANTISED_PREFIXES[graph])
    ]
    if not nodes:
        raise DetservoError("no backbone nodes found to quantise", where=onnx_path)
    out = int8_path(onnx_path)
    ort.set_default_logger_severity(3)  # the quantiser logs every unused initializer
    card = copy.deepcopy(fp32.card)
    card["name"], card["onnx"] = out.stem, out.name
    card.pop("calibration", None)  # the float model's box widths: the INT8 model has its own
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.stem}-") as tmp:
        tmp_out = Path(tmp) / out.name
        quantize_static(
            str(onnx_path),
            str(tmp_out),
            _Reader(fp32.input.name, inputs),
            quant_format=QuantFormat.QDQ,
            per_channel=True,
            activation_type=QuantType.QUInt8,
            weight_type=QuantType.QInt8,
            nodes_to_quantize=nodes,
            calibrate_method=CalibrationMethod.MinMax,
        )
        add_metadata(tmp_out, onnx_metadata(card))
        card["sha256"] = sha256_file(tmp_out)
        int8 = OnnxModel(tmp_out, card=card, threads=threads)
        speed = compare_speed(fp32, int8, frames[0]) if measure_speed else None
        card["parity"] = agreement(fp32, int8, frames[:8])
        card["quantisation"] = {
            "format": "QDQ static, weights int8 per channel, activations uint8, MinMax",
            "calibration": {"source": str(calib), "images": len(frames)},
            "quantised_nodes": len(nodes),
            "kept_float": KEPT_FLOAT[graph],
            "fp32_model": onnx_path.name,
            "speed": speed,
        }
        card["eval"] = None
        del int8
        # the card first, the model when it is in place: a failed write of either (a full
        # disk) leaves no model without its card
        card_file = card_path(out)
        write_card(card_file, card)
        try:
            tmp_out.replace(out)
        except BaseException:
            card_file.unlink(missing_ok=True)
            raise
    return card


def compare_speed(fp32, int8, frame: np.ndarray, repeats: int = 50) -> dict:
    from detservo.perf import cpu_name, median_time

    res = {}
    for name, m in (("fp32", fp32), ("int8", int8)):
        t = median_time(lambda m=m: m(frame, "RGB"), repeats=repeats, warmup=5)
        x = m.preprocess(frame, "RGB")
        tm = median_time(lambda m=m, x=x: m.run_graph(x), repeats=repeats, warmup=5)
        res[name] = {"ips": 1 / t, "model_ips": 1 / tm}
    res["speedup"] = res["int8"]["ips"] / res["fp32"]["ips"]
    res["model_speedup"] = res["int8"]["model_ips"] / res["fp32"]["model_ips"]
    res["threads"] = fp32.threads
    res["cpu"] = cpu_name()
    return res


def agreement(fp32, int8, frames: list[np.ndarray]) -> dict:
    """How far INT8 moves the detections (not a pass/fail check: 8 bits do move them)."""
    box_diff, score_diff, matched, total = [], [], 0, 0
    for f in frames:
        a, b = fp32(f, "RGB"), int8(f, "RGB")
        total += len(a)
        for i in range(len(a)):
            same = np.flatnonzero(b.class_ids == a.class_ids[i])
            if same.size == 0:
                continue
            j = same[np.argmin(np.abs(b.boxes[same] - a.boxes[i]).max(axis=1))]
            d = float(np.abs(b.boxes[j] - a.boxes[i]).max())
            if d <= 4.0:
                matched += 1
                box_diff.append(d)
                score_diff.append(abs(float(b.scores[j] - a.scores[i])))
    return {
        "images": len(frames),
        "fp32_detections": total,
        "int8_within_4px": matched,
        "median_box_diff_px": float(np.median(box_diff)) if box_diff else None,
        "median_score_diff": float(np.median(score_diff)) if score_diff else None,
        "note": "int8 vs fp32 at the card's score threshold; no torch parity for INT8",
    }
