"""``detservo data synth``: a synthetic RCLL dataset rendered from :mod:`detservo.scene`.

Image ``i`` of a run with seed ``s`` is drawn from its own generator,
``numpy.random.SeedSequence([s, i])``, so it does not depend on the order in which
worker processes handle the images: the same seed gives the same bytes with any
number of workers. Images go to splits by a seeded permutation (``splits``
fractions). The dataset is written through :class:`DatasetWriter`, so a failed or
killed run leaves no dataset at ``--out``.

``--config`` takes a path or a shipped name: ``rcll-synth`` (the default) or
``randomized-synth`` (:mod:`detservo.scene.randomized`: the RCLL world plus generic
labelled shapes, clutter, textures, lights, frames of several sizes and lenses; its
spec ``randomized.yaml`` lists the RCLL classes, then ball, box, cylinder, post, person).

Every image record carries ``camera`` (K, dist, T_world_camera) and ``synth``
(seed, index, layout, target; ``free_view`` in a randomized world); every annotation ``object`` (T_world_object,
size), ``visibility`` and ``truncated`` (the canonical dataset contract of
docs/ARCHITECTURE.md).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from detservo.config import load_config, to_dict
from detservo.datasets.canonical import DatasetWriter
from detservo.datasets.spec import DatasetSpec
from detservo.errors import ConfigError, DetservoError
from detservo.geometry.camera import PAPER_INTRINSICS, Camera
from detservo.outputs import check_not_in_place
from detservo.resources import shipped
from detservo.scene.effects import EffectsConfig, apply_effects
from detservo.scene.labels import compute_labels
from detservo.scene.layout import Layout, load_layout
from detservo.scene.randomized import RANDOMIZED_CLASSES, RandomizeConfig, sample_randomized_scene
from detservo.scene.render import render
from detservo.scene.sampling import SceneConfig, ViewConfig, sample_scene
from detservo.scene.surfaces import load_photos
from detservo.scene.world import LABEL_CLASSES

DEFAULT_CONFIG = shipped("datasets") / "rcll-synth.yaml"
SHIPPED_CONFIGS = ("rcll-synth", "randomized-synth")
"""Config names ``--config`` accepts besides paths (``resources/datasets/NAME.yaml``)."""


@dataclass(frozen=True)
class CameraConfig:
    width: int = 640
    height: int = 480
    fx: float = PAPER_INTRINSICS[0]
    fy: float = PAPER_INTRINSICS[1]
    cx: float = PAPER_INTRINSICS[2]
    cy: float = PAPER_INTRINSICS[3]
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def camera(self) -> Camera:
        return Camera(self.width, self.height, self.fx, self.fy, self.cx, self.cy, self.dist)


@dataclass(frozen=True)
class SynthConfig:
    """The generator config (the shipped ``rcll-synth.yaml`` and ``randomized-synth.yaml``;
    strict keys). ``randomize``: the randomized world of :mod:`detservo.scene.randomized`
    (its labelled classes then add the generic shapes); absent, the RCLL world."""

    name: str = "rcll-synth"
    spec: Path = Path("rcll.yaml")
    layouts: tuple[str, ...] = ("paper-evaluation", "grasping-challenge")
    splits: dict[str, float] = field(
        default_factory=lambda: {"train": 0.8, "val": 0.1, "test": 0.1}
    )
    min_visibility: float = 0.25
    jpeg_quality: int = 92
    camera: CameraConfig = field(default_factory=CameraConfig)
    view: ViewConfig = field(default_factory=ViewConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    effects: EffectsConfig = field(default_factory=EffectsConfig)
    randomize: RandomizeConfig | None = None

    @property
    def classes(self) -> tuple[str, ...]:
        """The labelled classes, in class-id order."""
        return RANDOMIZED_CLASSES if self.randomize is not None else LABEL_CLASSES

    def __post_init__(self):
        if not self.layouts:
            raise ValueError("layouts: name at least one layout")
        if (
            not self.splits
            or min(self.splits.values()) < 0
            or abs(sum(self.splits.values()) - 1) > 1e-6
        ):
            raise ValueError(
                f"splits must be non-negative fractions summing to 1, got {self.splits}"
            )
        if not 0 <= self.min_visibility <= 1:
            raise ValueError("min_visibility must lie in [0, 1]")
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError("jpeg_quality must lie in [1, 100]")


def load_synth_config(path: str | Path | None = None) -> tuple[SynthConfig, Path]:
    """The config and the folder its relative paths start from (default: the shipped file)."""
    path = resolve_synth_config(path)
    return load_config(SynthConfig, path), path.resolve().parent


def resolve_synth_config(source: str | Path | None) -> Path:
    """The config file: a path, or a shipped name (:data:`SHIPPED_CONFIGS`) without suffix."""
    if source is None:
        return DEFAULT_CONFIG
    path = Path(source)
    if path.suffix or path.exists():
        return path
    if str(source) in SHIPPED_CONFIGS:
        return shipped("datasets") / f"{source}.yaml"
    raise ConfigError(
        f"no such config (a YAML path, or a shipped name: {', '.join(SHIPPED_CONFIGS)})",
        where=str(source),
    )


def split_assignment(n: int, seed: int, fractions: dict[str, float]) -> list[str]:
    """Split name per image index: a seeded permutation cut at the cumulative fractions."""
    order = np.random.default_rng(np.random.SeedSequence([seed, 0x5911])).permutation(n)
    names = list(fractions)
    bounds = np.round(np.cumsum([fractions[k] for k in names]) * n).astype(int)
    out = [""] * n
    start = 0
    for name, stop in zip(names, bounds, strict=True):
        for idx in order[start:stop]:
            out[int(idx)] = name
        start = stop
    return out


@dataclass
class SynthImage:
    index: int
    jpeg: bytes
    width: int
    height: int
    record_extra: dict[str, Any]
    boxes: np.ndarray
    labels: np.ndarray
    annotation_extras: list[dict[str, Any]]


class ImageMaker:
    """Renders image ``index`` of a run (a picklable job for worker processes)."""

    def __init__(
        self,
        cfg: SynthConfig,
        layouts: list[Layout],
        seed: int,
        photos: np.ndarray | None = None,
    ):
        self.cfg = cfg
        self.layouts = layouts
        self.seed = seed
        self.camera = cfg.camera.camera()
        self.photos = photos  # the photo bank of a randomized config's textures folder

    def scene(self, index: int):
        """Image ``index``'s generator, scene, render and labels (before the camera effects)."""
        cfg = self.cfg
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, index]))
        if cfg.randomize is not None:
            scene = sample_randomized_scene(
                rng, self.layouts, cfg.scene, cfg.view, cfg.randomize, self.photos
            )
        else:
            scene = sample_scene(rng, self.layouts, self.camera, cfg.scene, cfg.view)
        result = render(scene.world, scene.camera, scene.settings)
        labels = compute_labels(result, scene.world, cfg.min_visibility)
        return rng, scene, result, labels

    def __call__(self, index: int) -> SynthImage:
        cfg = self.cfg
        rng, scene, result, labels = self.scene(index)
        rgb = apply_effects(result.rgb, rng, cfg.effects)
        ok, buf = cv2.imencode(
            ".jpg",
            cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR),
            [cv2.IMWRITE_JPEG_QUALITY, cfg.jpeg_quality],
        )
        if not ok:
            raise DetservoError(f"JPEG encoding failed for image {index}")
        record = {
            "camera": scene.camera.to_record(),
            "synth": {"seed": self.seed, "index": index, **scene.meta},
        }
        extras = [
            {
                "object": lab.object.to_record(),
                "visibility": round(lab.visibility, 6),
                "truncated": lab.truncated,
                "instance": lab.object.name,
            }
            for lab in labels
        ]
        boxes = np.array([lab.box for lab in labels], dtype=float).reshape(-1, 4)
        classes = np.array([lab.class_id for lab in labels], dtype=np.int64)
        cam = scene.camera
        return SynthImage(
            index, buf.tobytes(), cam.width, cam.height, record, boxes, classes, extras
        )


_worker_maker: ImageMaker | None = None


def _init_worker(maker: ImageMaker) -> None:
    global _worker_maker
    cv2.setNumThreads(1)
    _worker_maker = maker


def _work(index: int) -> SynthImage:
    assert _worker_maker is not None
    return _worker_maker(index)


def synthesize(
    out: str | Path,
    n: int,
    seed: int = 0,
    config: str | Path | None = None,
    workers: int = 2,
    overwrite: bool = False,
    progress: bool = True,
    split: str | None = None,
    name: str | None = None,
) -> dict[str, Any]:
    """Render ``n`` images into a canonical dataset at ``out``, named ``name`` (default:
    ``out``'s folder name, as ``data import`` and ``data merge`` name theirs; the config's
    own name stays in the provenance); returns a summary.

    ``split`` puts every image into that one split instead of the config's fractions
    (a test set rendered with another seed, for instance).
    """
    if n < 1:
        raise DetservoError(f"--n must be >= 1, got {n}")
    if workers < 1:
        raise DetservoError(f"--workers must be >= 1, got {workers}")
    check_not_in_place(out, [resolve_synth_config(config)])
    cfg, base = load_synth_config(config)
    if split is not None:
        if not split or "/" in split or split.startswith("."):
            raise DetservoError(f"--split must be a plain split name, got {split!r}")
        cfg = dataclasses.replace(cfg, splits={split: 1.0})
    spec = DatasetSpec.load(_resolve(base, cfg.spec))
    if tuple(spec.names) != cfg.classes:
        raise ConfigError(
            f"the synthetic generator labels {', '.join(cfg.classes)} in that order; "
            f"the spec has {', '.join(spec.names)}",
            where=_resolve(base, cfg.spec),
        )
    layout_sources = [_resolve_layout(base, name) for name in cfg.layouts]
    check_not_in_place(
        out, [_resolve(base, cfg.spec), *(s for s in layout_sources if isinstance(s, Path))]
    )
    layouts = [load_layout(source) for source in layout_sources]
    photos = None
    if cfg.randomize is not None and cfg.randomize.textures.folder is not None:
        photos = load_photos(_resolve(base, cfg.randomize.textures.folder))
    spec = DatasetSpec(
        name or Path(out).name,
        spec.classes,
        {
            **spec.provenance,
            "source": "detservo data synth",
            "command": f"detservo data synth --n {n} --seed {seed}"
            + (f" --config {config}" if config is not None else "")
            + (f" --split {split}" if split else "")
            + (f" --name {name}" if name else ""),
            "seed": seed,
            "n": n,
            "config": _config_record(cfg),
        },
    )
    maker = ImageMaker(cfg, layouts, seed, photos)
    split_of = split_assignment(n, seed, cfg.splits)
    counts = {name: 0 for name in cfg.splits}
    n_boxes = 0
    with DatasetWriter(out, spec, overwrite=overwrite) as writer:
        for item in _images(maker, n, workers, progress):
            split = split_of[item.index]
            file_name = writer.reserve_name(f"{split}/{item.index:06d}.jpg")
            path = writer.images_dir / file_name
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(item.jpeg)
            writer.add_image(
                split,
                file_name,
                item.width,
                item.height,
                item.boxes,
                item.labels,
                record_extra=item.record_extra,
                annotation_extras=item.annotation_extras,
            )
            counts[split] += 1
            n_boxes += len(item.labels)
    return {"out": str(out), "images": n, "boxes": n_boxes, "splits": counts}


def _config_record(cfg: SynthConfig) -> dict[str, Any]:
    """The config as provenance; an RCLL config (no ``randomize``) as it reads."""
    record = to_dict(cfg)
    if record.get("randomize") is None:
        record.pop("randomize", None)
    return record


def _images(maker: ImageMaker, n: int, workers: int, progress: bool):
    from detservo.progress import track

    if workers == 1:
        cv2.setNumThreads(1)
        it = map(maker, range(n))
        yield from (track(it, "synth", total=n) if progress else it)
        return
    ctx = mp.get_context("spawn")
    with ctx.Pool(workers, initializer=_init_worker, initargs=(maker,)) as pool:
        it = pool.imap(_work, range(n), chunksize=2)
        yield from (track(it, "synth", total=n) if progress else it)


def _resolve(base: Path, p: Path) -> Path:
    return p if p.is_absolute() else base / p


def _resolve_layout(base: Path, name: str) -> str | Path:
    candidate = base / name
    if name.endswith((".yaml", ".yml")):
        return candidate if not Path(name).is_absolute() else Path(name)
    return name
