"""detservo.scene: the synthetic RCLL world and its renderer (numpy and OpenCV only).

    from detservo.geometry import paper_camera, look_at
    from detservo.scene import load_layout, build_world, render, compute_labels

    world, machines = build_world(load_layout("grasping-challenge"))
    camera = paper_camera(look_at(eye, target))
    result = render(world, camera)            # rgb, depth (m), instance_ids
    labels = compute_labels(result, world)    # workpiece / conveyor / slide boxes

Modules: :mod:`~detservo.scene.world` (machines, workpieces, field),
:mod:`~detservo.scene.layout` (``resources/worlds/*.yaml``), :mod:`~detservo.scene.primitives`,
:mod:`~detservo.scene.raster`, :mod:`~detservo.scene.render`, :mod:`~detservo.scene.labels`,
:mod:`~detservo.scene.effects` (camera image effects), :mod:`~detservo.scene.sampling`
(random scenes and gripper-camera views for ``detservo data synth``),
:mod:`~detservo.scene.surfaces` (procedural and photo textures),
:mod:`~detservo.scene.randomized` (the randomized world of ``--config randomized-synth``:
generic labelled shapes, clutter, textures, lights, cameras).
"""

from detservo.scene.labels import Label, compute_labels
from detservo.scene.layout import Layout, build_world, load_layout
from detservo.scene.render import RenderResult, RenderSettings, render
from detservo.scene.world import LABEL_CLASSES, SceneObject, World, add_machine, add_workpiece

__all__ = [
    "LABEL_CLASSES",
    "Label",
    "Layout",
    "RenderResult",
    "RenderSettings",
    "SceneObject",
    "World",
    "add_machine",
    "add_workpiece",
    "build_world",
    "compute_labels",
    "load_layout",
    "render",
]
