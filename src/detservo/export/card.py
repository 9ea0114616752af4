"""The handoff card (``export/NAME.json``) and the contract between it and the ONNX file.

numpy / onnx-free: the robot side reads cards through this module. The card says
everything the robot needs to run the model and use its boxes:

- ``onnx``: the file name next to the card and its ``sha256``;
- ``graph``: ``ssd-raw``, ``points-raw`` or ``torchvision-full`` (see :mod:`detservo.export.graph`);
- ``input``: fixed ``width`` x ``height``, ``layout``, ``dtype``, ``colour`` (RGB),
  ``scale`` (pixel value x scale -> [0, 1]), ``resize`` (how a frame is brought to the
  input size), ``mean`` / ``std`` (applied inside the graph), ``normalisation_in_graph``;
- ``classes``: in id order, ``name`` and physical ``width`` / ``height`` (metres, or null);
- ``postprocess``: ``score_threshold`` (robot default), ``nms_iou``, ``topk_candidates``,
  ``max_detections`` (per image), for an R-CNN ``rpn_proposals`` (per image, fixed in
  the graph), for an SSD ``box_voting_iou`` (null: off; see
  :func:`detservo.export.runtime.box_voting`), for a ``points-raw`` graph
  ``level_points`` (the points of each pyramid level, in the graph's output order);
- ``eval``: the evaluation figures once measured (else null); ``speed``: the
  export-time speed comparison; ``provenance``: checkpoint, recipe, data hash;
- ``calibration`` (optional, written by ``detservo calibrate``): per class name the
  median ``width_ratio`` r = detected box width / true box width of this model in the
  robot's own frames, with how it was measured, and its ``seal``
  (:func:`calibration_seal`). The robot's
  :class:`~detservo.servo.detector.Detector` divides each box's width by its class's r
  about the box centre (see :func:`width_ratios`); ``detservo eval`` scores the boxes
  as the model gives them.

**Checked when read** (:func:`validate_card`): every field the robot relies on, by type
and range (sizes > 0 or null, thresholds in [0, 1], positive integer counts, the one
layout, colour, dtype and resize the runtime implements); a bad field is one
:class:`~detservo.errors.DetservoError` naming the card and the field.

**Sealed in the ONNX file.** The export writes into the ONNX file's metadata the
classes, input size and preprocessing (``detservo.classes``, ``detservo.input_size``,
``detservo.preprocessing``, ``detservo.graph``) and a copy of all the card's robot
fields (:func:`robot_fields`, canonical JSON under ``detservo.card``). The card's
``sha256`` covers the ONNX bytes, metadata included, so neither file can be edited
alone: at load (:func:`check_contract`) a card whose robot fields differ from the
copy is refused, naming the first field that differs, and so is an ONNX file without
the copy (re-export it). The calibration, measured after the export, cannot be in the
ONNX file: its ``seal`` is a sha256 over the width ratios and the ONNX file's sha256,
so a ratio edited by hand, or a block copied from another model's card, is refused,
naming the card and the field. (A checksum anyone can recompute with
:func:`calibration_seal`: it tells an edit from a measurement, it is no signature.)
The graph's own inputs and outputs (names, order, element
types, ranks, fixed sizes) are then held to the layout of the card's graph kind
(:mod:`detservo.export.layout`).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

from detservo.config import parse_json
from detservo.errors import DetservoError
from detservo.export.layout import check_layout

CARD_FORMAT = "detservo-card/1"
GRAPHS = ("ssd-raw", "points-raw", "torchvision-full")
LAYOUTS = {"ssd-raw": "NCHW", "points-raw": "NCHW", "torchvision-full": "CHW"}
RESIZE = "stretch to width x height, bilinear, half-pixel centres"
LETTERBOX = (
    "pad with grey 0.5 at the bottom or right to the aspect of width x height, then "
    "stretch to width x height, bilinear, half-pixel centres"
)
RESIZES = (RESIZE, LETTERBOX)
REQUIRED = ("format", "onnx", "sha256", "graph", "input", "classes", "postprocess")
INPUT_FIELDS = (
    "width",
    "height",
    "layout",
    "dtype",
    "colour",
    "scale",
    "resize",
    "mean",
    "std",
    "normalisation_in_graph",
)
POSTPROCESS_FIELDS = (
    "score_threshold",
    "nms_iou",
    "topk_candidates",
    "max_detections",
    "rpn_proposals",
    "box_voting_iou",
    "level_points",
)
SEALED_LATER = ("box_voting_iou", "level_points")
"""Postprocess fields added to the seal after the first exports; absent from an older
seal, each reads as null (off)."""
WIDTH_RATIO_RANGE = (0.8, 1.25)
"""A calibrated width ratio outside this range is refused. The measured ratios of the
exported models lie within 0.93-1.1 (10th-90th percentiles of their pairs 0.94-1.09);
a ratio of 1.25 puts an uncorrected object 20 % nearer than it is, beyond that the
pairs were mismatched, or the model is too far off for a width correction to rescue."""
CALIBRATION_RECALIBRATE = "run detservo calibrate --model MODEL.onnx again"
SEAL_KEY = "detservo.card"
REEXPORT = "re-export it: detservo export CHECKPOINT --out NAME.onnx --overwrite"
_MISSING = object()


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def card_path(onnx_path: str | Path) -> Path:
    return Path(onnx_path).with_suffix(".json")


def read_card(path: str | Path) -> dict[str, Any]:
    """Read and check a card (one-line DetservoError on any problem, see :func:`validate_card`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DetservoError(
            "model card not found (export writes NAME.json beside NAME.onnx)", where=path
        ) from None
    except UnicodeDecodeError as exc:
        raise DetservoError(f"card is not JSON: {exc}", where=path) from None
    card = parse_json(text, path)
    validate_card(card, path)
    return card


def validate_card(card: Any, where: str | Path) -> None:
    """Refuse (one line naming ``where`` and the field) a card that is not well formed."""
    if not isinstance(card, dict):
        raise DetservoError("card is not a JSON object", where=where)
    missing = [k for k in REQUIRED if k not in card]
    if missing:
        raise DetservoError(f"card lacks {', '.join(missing)}", where=where)
    if card["format"] != CARD_FORMAT:
        raise DetservoError(f"card format {card['format']!r} is not {CARD_FORMAT!r}", where=where)
    if not isinstance(card["onnx"], str) or not card["onnx"]:
        _bad("onnx", "a file name", card["onnx"], where)
    sha = card["sha256"]
    if not (isinstance(sha, str) and re.fullmatch(r"[0-9a-f]{64}", sha)):
        _bad("sha256", "64 lower-case hex digits", sha, where)
    validate_robot_fields(card, where)
    if card.get("calibration") is not None:
        validate_calibration(card, where)


def validate_calibration(card: dict[str, Any], where: str | Path) -> None:
    """``calibration.width_ratio``: an object whose keys are class names of the card and
    whose values are numbers in :data:`WIDTH_RATIO_RANGE` or null (not measured), and
    ``calibration.seal`` its :func:`calibration_seal` for the card's ONNX file."""
    block = _object(card, "calibration", where)
    ratios = block.get("width_ratio", _MISSING)
    if not isinstance(ratios, dict):
        _bad("calibration.width_ratio", "an object {class name: ratio}", ratios, where)
    names = [c.get("name") for c in card["classes"]]
    lo, hi = WIDTH_RATIO_RANGE
    for name, value in ratios.items():
        if name not in names:
            raise DetservoError(
                f"card field calibration.width_ratio names class {name!r}, which the card "
                f"does not have ({', '.join(map(str, names))})",
                where=where,
            )
        if value is not None:
            _number(ratios, f"calibration.width_ratio.{name}", name, where, lo, high=hi)
    seal = block.get("seal", _MISSING)
    if seal is _MISSING:
        raise DetservoError(
            "card field calibration.seal is absent: the calibration was not written by "
            f"detservo calibrate; {CALIBRATION_RECALIBRATE}",
            where=where,
        )
    if seal != calibration_seal(card["sha256"], ratios):
        raise DetservoError(
            "refused: card field calibration.width_ratio does not match calibration.seal "
            f"(edited by hand, or another model's calibration); {CALIBRATION_RECALIBRATE}",
            where=where,
        )


def calibration_seal(onnx_sha256: str, width_ratio: dict[str, Any]) -> str:
    """The seal of a calibration: the sha256 (hex) of the canonical JSON of
    ``{"onnx_sha256": ..., "width_ratio": {class name: ratio or null}}``."""
    text = canonical_json({"onnx_sha256": onnx_sha256, "width_ratio": width_ratio})
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def sealed_calibration(card: dict[str, Any], block: dict[str, Any]) -> dict[str, Any]:
    """``block`` (a calibration of the model of ``card``) with its ``seal``."""
    return {**block, "seal": calibration_seal(card["sha256"], block["width_ratio"])}


def width_ratios(card: dict[str, Any]) -> list[float]:
    """The calibrated width ratio of each class in id order; 1.0 (no correction) where
    the card has no calibration or the class's ratio is null."""
    block = card.get("calibration") or {}
    ratios = block.get("width_ratio") or {}
    return [float(ratios.get(c["name"]) or 1.0) for c in card["classes"]]


def validate_robot_fields(card: dict[str, Any], where: str | Path) -> None:
    """Type and range checks of what the robot uses: graph, input, classes, postprocess."""
    graph = card.get("graph")
    if graph not in GRAPHS:
        raise DetservoError(f"unknown graph kind {graph!r} ({', '.join(GRAPHS)})", where=where)
    inp = _object(card, "input", where)
    for key in ("width", "height"):
        _integer(inp, f"input.{key}", key, where)
    _choice(inp, "input.layout", "layout", (LAYOUTS[graph],), where, f" for graph {graph}")
    _choice(inp, "input.dtype", "dtype", ("float32",), where)
    _choice(inp, "input.colour", "colour", ("RGB",), where)
    _choice(inp, "input.resize", "resize", RESIZES, where, " (the resizes the runtime does)")
    _number(inp, "input.scale", "scale", where, low=0.0, low_open=True)
    for key in ("mean", "std"):
        value = inp.get(key, _MISSING)
        if not (isinstance(value, list) and len(value) == 3 and all(map(_is_real, value))):
            _bad(f"input.{key}", "a list of 3 finite numbers", value, where)
    if not all(v > 0 for v in inp["std"]):
        _bad("input.std", "3 numbers > 0", inp["std"], where)
    if inp.get("normalisation_in_graph", _MISSING) is not True:
        _bad(
            "input.normalisation_in_graph",
            "true (the runtime does not normalise)",
            inp.get("normalisation_in_graph", _MISSING),
            where,
        )
    classes = card.get("classes")
    if not isinstance(classes, list) or not classes:
        _bad("classes", "a non-empty list of {name, width, height}", classes, where)
    names = set()
    for k, c in enumerate(classes):
        field = f"classes[{k}]"
        if not isinstance(c, dict):
            _bad(field, "an object {name, width, height}", c, where)
        name = c.get("name", _MISSING)
        if not isinstance(name, str) or not name.strip():
            _bad(f"{field}.name", "a non-empty string", name, where)
        if name in names:
            _bad(f"{field}.name", "a name no other class has", name, where)
        names.add(name)
        for key in ("width", "height"):
            value = c.get(key, _MISSING)
            if value is not None and not (_is_real(value) and value > 0):
                _bad(f"{field}.{key}", "a size in metres > 0, or null where unknown", value, where)
    post = _object(card, "postprocess", where)
    _number(post, "postprocess.score_threshold", "score_threshold", where, 0.0, high=1.0)
    _number(post, "postprocess.nms_iou", "nms_iou", where, 0.0, high=1.0)
    _integer(post, "postprocess.max_detections", "max_detections", where)
    for key in ("topk_candidates", "rpn_proposals"):
        if post.get(key) is not None:
            _integer(post, f"postprocess.{key}", key, where, " (or null)")
    if post.get("box_voting_iou") is not None:
        _number(post, "postprocess.box_voting_iou", "box_voting_iou", where, 0.0, high=1.0)
    _level_points(post, graph, where)


def _level_points(post: dict, graph: str, where) -> None:
    """``postprocess.level_points``: a points-raw graph's points per level, a non-empty
    list of integers >= 1; null or absent for the other graphs."""
    value = post.get("level_points")
    if graph != "points-raw":
        if value is not None:
            _bad("postprocess.level_points", f"null for graph {graph}", value, where)
        return
    if not (
        isinstance(value, list)
        and value
        and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value)
    ):
        _bad(
            "postprocess.level_points",
            "a non-empty list of integers >= 1 (the points per level) for graph points-raw",
            post.get("level_points", _MISSING),
            where,
        )


def robot_fields(card: dict[str, Any]) -> dict[str, Any]:
    """What the robot relies on: graph, the input fields, each class's name and size,
    the postprocess thresholds and counts (absent optional fields as null)."""
    inp, post = card["input"], card["postprocess"]
    return {
        "graph": card["graph"],
        "input": {k: inp.get(k) for k in INPUT_FIELDS},
        "classes": [
            {"name": c.get("name"), "width": c.get("width"), "height": c.get("height")}
            for c in card["classes"]
        ],
        "postprocess": {k: post.get(k) for k in POSTPROCESS_FIELDS},
    }


def canonical_json(value: Any) -> str:
    """Sorted keys, no spaces, no NaN: one text for one value."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def onnx_metadata(card: dict[str, Any]) -> dict[str, str]:
    """The key/value pairs written into the ONNX file (and checked against the card)."""
    inp = card["input"]
    return {
        "detservo.classes": json.dumps([c["name"] for c in card["classes"]]),
        "detservo.input_size": json.dumps([inp["width"], inp["height"]]),
        "detservo.preprocessing": json.dumps(
            {k: inp[k] for k in ("colour", "scale", "resize", "mean", "std", "layout")}
        ),
        "detservo.graph": card["graph"],
        SEAL_KEY: canonical_json(robot_fields(card)),
    }


def check_contract(
    card: dict[str, Any], onnx_path: Path, metadata: dict[str, str], inputs, outputs, where
) -> None:
    """Refuse (one line) a model whose checksum, metadata, inputs or outputs disagree with
    the card. ``inputs`` / ``outputs``: the graph's tensors as onnxruntime describes them
    (``session.get_inputs()``, ``get_outputs()``), checked against the card's graph kind
    by :func:`~detservo.export.layout.check_layout`."""
    digest = sha256_file(onnx_path)
    if digest != card["sha256"]:
        raise DetservoError(
            f"refused: sha256 of the ONNX file is {digest[:12]}..., the card says "
            f"{str(card['sha256'])[:12]}... (file changed or wrong card)",
            where=where,
        )
    sealed = metadata.get(SEAL_KEY)
    if sealed is None:
        raise DetservoError(
            f"refused: the ONNX file holds no copy of the card's robot fields ({SEAL_KEY} "
            f"metadata), so an edited card cannot be told apart; {REEXPORT}",
            where=where,
        )
    _check_seal(card, sealed, where)
    for key, value in onnx_metadata(card).items():
        if key == SEAL_KEY:
            continue
        got = metadata.get(key)
        if got is None:
            raise DetservoError(f"refused: the ONNX file has no {key} metadata", where=where)
        if not (got == value if key == "detservo.graph" else _same_json(got, value)):
            raise DetservoError(
                f"refused: {key} in the ONNX file is {got}, the card says {value}", where=where
            )
    check_layout(card, inputs, outputs, where)


def _same_json(got: str, value: str) -> bool:
    try:
        return json.loads(got) == json.loads(value)
    except (json.JSONDecodeError, RecursionError):
        return False


def _check_seal(card: dict[str, Any], sealed: str, where) -> None:
    try:
        exported = json.loads(sealed)
    except (json.JSONDecodeError, RecursionError):
        exported = None
    if not isinstance(exported, dict):
        raise DetservoError(
            f"refused: the ONNX file's {SEAL_KEY} metadata is not a JSON object", where=where
        )
    post = exported.get("postprocess")
    if isinstance(post, dict):
        for key in SEALED_LATER:  # a seal that predates the field: it was off
            post.setdefault(key, None)
    diff = _first_difference(robot_fields(card), exported)
    if diff is not None:
        field, ours, theirs = diff
        raise DetservoError(
            f"refused: card field {field} is {_show(ours)}, the model was exported with "
            f"{_show(theirs)} (an edited card, or another export's)",
            where=where,
        )


def _first_difference(a: Any, b: Any, path: str = ""):
    """(field path, a's value, b's value) of the first place a and b differ, else None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            diff = _first_difference(
                a.get(key, _MISSING), b.get(key, _MISSING), f"{path}.{key}" if path else key
            )
            if diff is not None:
                return diff
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for k, (x, y) in enumerate(zip(a, b, strict=True)):
            diff = _first_difference(x, y, f"{path}[{k}]")
            if diff is not None:
                return diff
        return None
    if isinstance(a, bool) or isinstance(b, bool):
        same = a is b
    else:
        same = type(a) is type(b) or (_is_real(a) and _is_real(b))
        same = same and a == b
    return None if same else (path, a, b)


def _show(value: Any) -> str:
    if value is _MISSING:
        return "absent"
    if isinstance(value, list) and value and isinstance(value[0], dict):
        return f"{len(value)} entries"
    return json.dumps(value)


def _is_real(value: Any) -> bool:
    """A finite int or float; bool is not a number here."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _bad(field: str, what: str, value: Any, where) -> None:
    shown = "absent" if value is _MISSING else repr(value)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    raise DetservoError(f"card field {field} must be {what}, not {shown}", where=where)


def _object(card: dict, key: str, where) -> dict:
    value = card.get(key, _MISSING)
    if not isinstance(value, dict):
        _bad(key, "an object", value, where)
    return value


def _integer(block: dict, field: str, key: str, where, also: str = "") -> None:
    value = block.get(key, _MISSING)
    if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
        _bad(field, f"an integer >= 1{also}", value, where)


def _number(
    block: dict,
    field: str,
    key: str,
    where,
    low: float,
    high: float | None = None,
    low_open: bool = False,
) -> None:
    value = block.get(key, _MISSING)
    ok = _is_real(value) and (value > low if low_open else value >= low)
    ok = ok and (high is None or value <= high)
    if not ok:
        span = f"in [{low:g}, {high:g}]" if high is not None else f"> {low:g}"
        _bad(field, f"a number {span}", value, where)


def _choice(block: dict, field: str, key: str, allowed: tuple, where, why: str = "") -> None:
    value = block.get(key, _MISSING)
    if value not in allowed or not isinstance(value, str):
        _bad(field, " or ".join(repr(a) for a in allowed) + why, value, where)


def write_card(path: str | Path, card: dict[str, Any], overwrite: bool = True) -> None:
    """Write ``card`` atomically; without ``overwrite`` an existing ``path`` is refused."""
    from detservo.atomic import atomic_file

    with atomic_file(path, overwrite=overwrite) as tmp:
        tmp.write_text(json.dumps(card, indent=2), encoding="utf-8")
