"""The handoff card (``export/NAME.json``) and the contract between it and the ONNX file.

numpy / onnx-free: the robot side reads cards through this module. The card says
everything the robot needs to run the model and use its boxes:

- ``onnx``: the file name next to the card and its ``sha256``;
- ``graph``: ``ssd-raw`` or ``torchvision-full`` (see :mod:`detservo.export.graph`);
- ``input``: fixed ``width`` x ``height``, ``layout``, ``dtype``, ``colour`` (RGB),
  ``scale`` (pixel value x scale -> [0, 1]), ``resize`` (how a frame is brought to the
  input size), ``mean`` / ``std`` (applied inside the graph), ``normalisation_in_graph``;
- ``classes``: in id order, ``name`` and physical ``width`` / ``height`` (metres, or null);
- ``postprocess``: ``score_threshold`` (robot default), ``nms_iou``, ``topk_candidates``,
  ``max_detections`` (per image) and, for an R-CNN, ``rpn_proposals`` (per image, fixed in
  the graph);
- ``eval``: the evaluation figures once measured (else null); ``speed``: the
  export-time speed comparison; ``provenance``: checkpoint, recipe, data hash.

The same classes and input size are written into the ONNX file's metadata
(``detservo.classes``, ``detservo.input_size``, ``detservo.preprocessing``) so that a
card paired with another model's file is caught.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from detservo.errors import DetservoError

CARD_FORMAT = "detservo-card/1"
GRAPHS = ("ssd-raw", "torchvision-full")
REQUIRED = ("format", "onnx", "sha256", "graph", "input", "classes", "postprocess")


def sha256_file(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def card_path(onnx_path: str | Path) -> Path:
    return Path(onnx_path).with_suffix(".json")


def read_card(path: str | Path) -> dict[str, Any]:
    """Read and shape-check a card (one-line DetservoError on any problem)."""
    path = Path(path)
    try:
        card = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DetservoError(
            "model card not found (export writes NAME.json beside NAME.onnx)", where=path
        ) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DetservoError(f"card is not JSON: {exc}", where=path) from None
    if not isinstance(card, dict):
        raise DetservoError("card is not a JSON object", where=path)
    missing = [k for k in REQUIRED if k not in card]
    if missing:
        raise DetservoError(f"card lacks {', '.join(missing)}", where=path)
    if card["format"] != CARD_FORMAT:
        raise DetservoError(f"card format {card['format']!r} is not {CARD_FORMAT!r}", where=path)
    if card["graph"] not in GRAPHS:
        raise DetservoError(
            f"unknown graph kind {card['graph']!r} ({', '.join(GRAPHS)})", where=path
        )
    inp = card["input"]
    if not (isinstance(inp.get("width"), int) and isinstance(inp.get("height"), int)):
        raise DetservoError("card input needs integer width and height", where=path)
    if not card["classes"] or not all(isinstance(c, dict) and "name" in c for c in card["classes"]):
        raise DetservoError(
            "card classes must be a non-empty list of {name, width, height}", where=path
        )
    return card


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
    }


def check_contract(
    card: dict[str, Any], onnx_path: Path, metadata: dict[str, str], input_shape, where
) -> None:
    """Refuse (one line) a model whose checksum, metadata or input shape disagrees with the card."""
    digest = sha256_file(onnx_path)
    if digest != card["sha256"]:
        raise DetservoError(
            f"refused: sha256 of the ONNX file is {digest[:12]}..., the card says "
            f"{str(card['sha256'])[:12]}... (file changed or wrong card)",
            where=where,
        )
    expected = onnx_metadata(card)
    for key, value in expected.items():
        got = metadata.get(key)
        if got is None:
            raise DetservoError(f"refused: the ONNX file has no {key} metadata", where=where)
        same = got == value if key == "detservo.graph" else json.loads(got) == json.loads(value)
        if not same:
            raise DetservoError(
                f"refused: {key} in the ONNX file is {got}, the card says {value}", where=where
            )
    h, w = card["input"]["height"], card["input"]["width"]
    if list(input_shape[-2:]) != [h, w]:
        raise DetservoError(
            f"refused: the graph's input is {list(input_shape)}, the card says {h} x {w}",
            where=where,
        )


def write_card(path: str | Path, card: dict[str, Any]) -> None:
    from detservo.atomic import atomic_file

    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(card, indent=2), encoding="utf-8")
