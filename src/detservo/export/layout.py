"""The inputs and outputs each graph kind has, and the check of a loaded graph against them.

No onnx, no torch (the robot side runs this): a graph is described by what onnxruntime's
session says of it (``session.get_inputs()`` / ``get_outputs()``: each tensor's ``name``,
``shape`` (an int where the size is fixed, a name or None where it is not) and element
``type``, e.g. ``tensor(float)``).

With H x W the card's input size, C its number of classes and P the sum of its
``postprocess.level_points`` (what the tensors hold: :mod:`detservo.export.graph`):

=================  ===========================  ========================================
graph              input                        outputs, in this order
=================  ===========================  ========================================
ssd-raw            images float32 [1, 3, H, W]  boxes float32 [anchors, 4],
                                                scores float32 [anchors, C]
points-raw         images float32 [1, 3, H, W]  boxes float32 [P, 4],
                                                scores float32 [P, C]
torchvision-full   images float32 [3, H, W]     boxes float32 [detections, 4],
                                                labels int64 [detections],
                                                scores float32 [detections]
=================  ===========================  ========================================

INT8 exports (QDQ) keep their float graph's inputs and outputs. The input's sizes must
all be fixed and equal these; an output's size is compared where the graph fixes it
(``anchors`` is fixed in an SSD graph, P in a points-raw graph, whose card gives it,
``detections`` varies per frame), and a size
named alike (``anchors``, ``detections``) must be the same in every output that has it.
A graph that differs in the number, order or names of its tensors, an element type, a
rank or a size is refused in one line: its outputs would otherwise be read as
something they are not.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from detservo.errors import DetservoError


@dataclass(frozen=True)
class TensorSpec:
    """A tensor of a graph kind: name, element type, and per dimension a fixed size
    (int), a size the card gives (``"H"``, ``"W"``, ``"C"``, ``"P"``) or a size shared between
    tensors (any other name)."""

    name: str
    dtype: str
    dims: tuple[int | str, ...]


_IMAGE = "images"
GRAPH_LAYOUTS: dict[str, tuple[tuple[TensorSpec, ...], tuple[TensorSpec, ...]]] = {
    "ssd-raw": (
        (TensorSpec(_IMAGE, "float32", (1, 3, "H", "W")),),
        (
            TensorSpec("boxes", "float32", ("anchors", 4)),
            TensorSpec("scores", "float32", ("anchors", "C")),
        ),
    ),
    "points-raw": (
        (TensorSpec(_IMAGE, "float32", (1, 3, "H", "W")),),
        (
            TensorSpec("boxes", "float32", ("P", 4)),
            TensorSpec("scores", "float32", ("P", "C")),
        ),
    ),
    "torchvision-full": (
        (TensorSpec(_IMAGE, "float32", (3, "H", "W")),),
        (
            TensorSpec("boxes", "float32", ("detections", 4)),
            TensorSpec("labels", "int64", ("detections",)),
            TensorSpec("scores", "float32", ("detections",)),
        ),
    ),
}
"""(inputs, outputs) of each graph kind (module doc)."""

_ORT_TYPES = {
    "tensor(float)": "float32",
    "tensor(double)": "float64",
    "tensor(float16)": "float16",
    "tensor(bfloat16)": "bfloat16",
    "tensor(int64)": "int64",
    "tensor(int32)": "int32",
    "tensor(int16)": "int16",
    "tensor(int8)": "int8",
    "tensor(uint8)": "uint8",
    "tensor(bool)": "bool",
}


def check_layout(
    card: dict[str, Any], inputs: Sequence[Any], outputs: Sequence[Any], where
) -> None:
    """Refuse (one line naming ``where``) a graph whose inputs or outputs (onnxruntime
    NodeArgs, or anything with ``name``, ``shape``, ``type``) differ from the layout of
    the card's graph kind (module doc)."""
    graph = card["graph"]
    spec_in, spec_out = GRAPH_LAYOUTS[graph]
    given = {
        "H": card["input"]["height"],
        "W": card["input"]["width"],
        "C": len(card["classes"]),
    }
    levels = card["postprocess"].get("level_points")
    if graph == "points-raw" and levels:
        given["P"] = sum(levels)
    layout = f"the card's {graph} layout"
    _check_names("input", spec_in, inputs, layout, where)
    _check_names("output", spec_out, outputs, layout, where)
    shared: dict[str, tuple[int, str]] = {}
    for kind, specs, tensors in (("input", spec_in, inputs), ("output", spec_out, outputs)):
        for spec, tensor in zip(specs, tensors, strict=True):
            _check_tensor(kind, spec, tensor, given, shared, layout, where)


def _check_names(kind: str, specs, tensors, layout: str, where) -> None:
    names = [str(t.name) for t in tensors]
    wanted = [s.name for s in specs]
    if len(names) != len(wanted):
        raise DetservoError(
            f"refused: the graph has {_count(len(names), kind)} ({', '.join(names) or 'none'}), "
            f"{layout} has {len(wanted)} ({', '.join(wanted)})",
            where=where,
        )
    if names != wanted:
        raise DetservoError(
            f"refused: the graph's {kind}s are {', '.join(names)}, {layout} names them "
            f"{', '.join(wanted)}",
            where=where,
        )


def _check_tensor(kind, spec: TensorSpec, tensor, given, shared, layout: str, where) -> None:
    label = f"the graph's {kind} {spec.name}"
    dtype = _ORT_TYPES.get(str(tensor.type), str(tensor.type))
    if dtype != spec.dtype:
        raise DetservoError(f"refused: {label} is {dtype}, {layout} says {spec.dtype}", where=where)
    shape = list(tensor.shape) if tensor.shape is not None else []
    wanted = [given.get(d, d) if isinstance(d, str) else d for d in spec.dims]
    if len(shape) != len(wanted):
        raise DetservoError(
            f"refused: {label} has rank {len(shape)} ({_show(shape)}), {layout} has rank "
            f"{len(wanted)} ({_show(wanted)})",
            where=where,
        )
    for size, want in zip(shape, wanted, strict=True):
        fixed = isinstance(size, int) and size >= 0
        if isinstance(want, int):
            if (fixed or kind == "input") and size != want:  # an input's sizes must be fixed
                raise DetservoError(
                    f"refused: {label} is {_show(shape)}, {layout} says {_show(wanted)}",
                    where=where,
                )
        elif fixed:
            first = shared.setdefault(want, (size, spec.name))
            if first[0] != size:
                raise DetservoError(
                    f"refused: {label} has {size} {want}, its output {first[1]} {first[0]} "
                    f"({layout}: the same number in both)",
                    where=where,
                )


def _count(n: int, kind: str) -> str:
    return f"{n} {kind}" + ("" if n == 1 else "s")


def _show(shape) -> str:
    return "[" + ", ".join("?" if d is None else str(d) for d in shape) + "]"
