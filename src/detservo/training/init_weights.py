"""Weight initialisation of a new run (``recipe.weights``): random, COCO, one of our
checkpoints or a plain state dict, or an exported ONNX model with its card.

Weights of other classes than the dataset's give the features and the box regression and a
new class head (:func:`without_class_head`) when the recipe (``other_classes: new_head``)
or an explicit ``--train`` asks for one. Where the dataset's classes include every class of
the weights (a base that learns generic shapes beside the RCLL classes), the class head is
kept and each known class keeps its own score rows (:func:`class_rows_by_name`). An
SSDlite's backbone goes into an R-CNN or FCOS
with an FPN body (:mod:`detservo.training.backbone_transfer`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from detservo.datasets.canonical import Dataset
from detservo.errors import DetservoError
from detservo.training.backbone_transfer import has_fpn_body, ssdlite_backbone_as_fpn_body
from detservo.training.checkpoint import FORMAT, load_checkpoint, model_state
from detservo.training.recipe import TrainRecipe
from detservo.training.registry import adapt_state_dict, build_model, coco_state_dict

CALIBRATION_IMAGES = 32
"""Training images on which an ONNX model's BatchNorm statistics are re-estimated."""


def init_weights(
    model: torch.nn.Module, recipe: TrainRecipe, dataset: Dataset, explicit_train: bool
) -> str:
    """Load ``recipe.weights`` into ``model``; returns a one-line description."""
    if recipe.weights == "none":
        return "random initialisation"
    if recipe.weights == "coco":
        copied, kept = adapt_state_dict(model, coco_state_dict(recipe.model))
        return (
            f"COCO weights ({len(copied)} tensors; class head re-initialised: {len(kept)} tensors)"
        )
    if str(recipe.weights).lower().endswith(".onnx"):
        return _init_from_onnx(model, recipe, dataset, explicit_train)
    ckpt = load_checkpoint(recipe.weights)
    theirs = [c["name"] for c in ckpt["spec"]["classes"]] if ckpt.get("spec") else None
    new_head = theirs is not None and _check_classes(
        theirs, dataset, recipe, explicit_train, recipe.weights
    )
    if ckpt.get("format") == FORMAT and ckpt.get("model_name") == recipe.model:
        _check_anchors((ckpt.get("recipe") or {}).get("anchor_scales"), recipe, recipe.weights)
    copied, kept = _fit_state(model, model_state(ckpt), new_head, theirs, dataset.class_names)
    return f"{recipe.weights} ({len(copied)} tensors copied, {len(kept)} re-initialised)"


def _fit_state(
    model: torch.nn.Module,
    state: dict[str, torch.Tensor],
    new_class_head: bool = False,
    theirs: list[str] | None = None,
    ours: list[str] | None = None,
) -> tuple[list[str], list[str]]:
    """``adapt_state_dict``, with an SSDlite backbone renamed first when ``model`` is an
    R-CNN with an FPN body (:mod:`detservo.training.backbone_transfer`). With
    ``new_class_head`` the weights' classes ``theirs`` differ from the model's ``ours``:
    the class rows move by name when ``ours`` include all of ``theirs``
    (:func:`class_rows_by_name`), else the class head is dropped (:func:`without_class_head`)."""
    if new_class_head and theirs is not None and set(theirs) <= set(ours or ()):
        state = class_rows_by_name(state, model, theirs, ours)
    elif new_class_head:
        state = without_class_head(state)
    if has_fpn_body(model):
        state = ssdlite_backbone_as_fpn_body(state, model) or state
    return adapt_state_dict(model, state)


def _check_classes(
    theirs: list[str],
    dataset: Dataset,
    recipe: TrainRecipe,
    explicit_train: bool,
    where,
    source: str = "checkpoint",
) -> bool:
    """Whether the weights' classes ``theirs`` differ from the dataset's, so that a new
    class head is trained (:func:`without_class_head`); raises unless the recipe
    (``other_classes: new_head``) or an explicit ``--train`` asks for one."""
    if theirs == dataset.class_names:
        return False
    if recipe.other_classes != "new_head" and not explicit_train:
        raise DetservoError(
            f"{source} classes {theirs} differ from the dataset's {dataset.class_names}; "
            "pass --train head|head+neck|all (or set other_classes: new_head in the recipe) "
            "to train a new class head",
            where=where,
        )
    return True


CLASS_HEAD_KEYS = (
    "classification_head",
    "head.classification.",
    "roi_heads.box_predictor.cls_score",
)
"""Parameter-name parts of the class head (SSD, RetinaNet, FCOS: every layer of the
classification head; the distribution-edge detector: every layer of its per-level class
branches; Faster R-CNN: the class scoring layer)."""


def without_class_head(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``state`` less its class head: weights trained on other classes give the features
    and the box regression, never the scores of classes that happen to share an index."""
    return {k: v for k, v in state.items() if not any(part in k for part in CLASS_HEAD_KEYS)}


def class_rows_by_name(
    state: dict[str, torch.Tensor],
    model: torch.nn.Module,
    theirs: list[str],
    ours: list[str],
) -> dict[str, torch.Tensor]:
    """``state`` for a model of classes ``ours`` that include all of ``theirs``.

    A class-head output tensor has one row per class (the distribution-edge detector: N
    rows) or per class and the background (torchvision's FCOS and R-CNNs: N + 1, row 0 the
    background). Such a tensor becomes ``model``'s shape: row ``ours.index(name)`` takes
    row ``theirs.index(name)``; a class the weights do not know keeps the model's fresh
    rows (the prior bias). Class-head tensors of neither form (SSD's rows per anchor and
    class) are dropped, so they start fresh; the rest is unchanged."""
    own = model.state_dict()
    out = {}
    for key, value in state.items():
        if not any(part in key for part in CLASS_HEAD_KEYS) or key not in own:
            out[key] = value
            continue
        target = own[key]
        if target.shape == value.shape and (
            target.dim() == 0 or target.shape[0] not in (len(ours), len(ours) + 1)
        ):
            out[key] = value  # the class branch's trunk: no per-class rows
            continue
        offset = value.shape[0] - len(theirs)
        if offset not in (0, 1) or target.shape[0] - len(ours) != offset:
            continue
        rows = target.clone()
        rows[:offset] = value[:offset]
        for k, name in enumerate(theirs):
            rows[offset + ours.index(name)] = value[offset + k]
        out[key] = rows
    return out


def _check_anchors(theirs: list[float] | None, recipe: TrainRecipe, where) -> None:
    ours = list(recipe.anchor_scales) if recipe.anchor_scales is not None else None
    if theirs != ours:
        raise DetservoError(
            f"checkpoint was trained with anchor_scales {theirs}, the recipe has "
            f"{ours}: its box head would decode against other anchors",
            where=where,
        )


def _init_from_onnx(
    model: torch.nn.Module, recipe: TrainRecipe, dataset: Dataset, explicit_train: bool
) -> str:
    """Weights from an exported model and its card (:mod:`detservo.training.onnx_weights`),
    BatchNorm re-estimated on training images."""
    from detservo.export.card import card_path, read_card
    from detservo.training.onnx_weights import check_trainable, unfold_onnx

    where = recipe.weights
    if not Path(where).is_file():
        raise DetservoError("ONNX model not found", where=where)
    card = read_card(card_path(where))
    check_trainable(card, where)  # before any model is built
    source_name = str(card.get("model_name"))
    backbone_only = source_name != recipe.model
    if backbone_only and not (source_name.startswith("ssdlite") and has_fpn_body(model)):
        raise DetservoError(_model_mismatch(source_name, recipe.model), where=where)
    theirs = [c["name"] for c in card["classes"]]
    new_head = _check_classes(theirs, dataset, recipe, explicit_train, where, "model")
    made_with = (card.get("provenance") or {}).get("recipe")
    if made_with is not None and not backbone_only:
        _check_anchors(made_with.get("anchor_scales"), recipe, where)
    # the source's own anchors: the unfolded graph is checked against the file's boxes
    anchor_scales = (
        (made_with or {}).get("anchor_scales") if backbone_only else recipe.anchor_scales
    )
    width, height = int(card["input"]["width"]), int(card["input"]["height"])
    source = build_model(  # a torchvision-full graph's input is the resize of its shorter side
        source_name,
        len(card["classes"]),
        height,
        tuple(anchor_scales) if anchor_scales else None,
        input_width=width if width != height and card["graph"] == "ssd-raw" else None,
    )
    split = dataset["train"]
    picks = np.unique(np.linspace(0, len(split) - 1, min(CALIBRATION_IMAGES, len(split))).round())
    report = unfold_onnx(source, where, [split.read_image(int(i)) for i in picks])
    copied, kept = _fit_state(
        model, source.state_dict(), new_head, None if backbone_only else theirs, dataset.class_names
    )
    what = f"{source_name} backbone" if backbone_only else "tensors"
    return f"{where} ({report.describe()}; {len(copied)} {what} copied, {len(kept)} re-initialised)"


def _model_mismatch(source_name: str, target: str) -> str:
    """Why the export of ``source_name`` cannot start a ``target`` model: an export trains
    as its own model; an SSDlite's backbone also goes into a model with an FPN body."""
    what = f"the export is a {source_name}, the recipe trains a {target}"
    if source_name.startswith("ssdlite"):
        return (
            f"{what}: an SSDlite export trains as itself or gives its backbone to a model "
            "with an FPN body (an R-CNN or FCOS), which this one has not"
        )
    return (
        f"{what}: a {source_name} export trains only as a {source_name} (a recipe with "
        f"model: {source_name})"
    )
