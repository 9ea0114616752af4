"""The ``detservo`` command line: a thin typer layer over the stage APIs.

Each command parses its options, calls one stage function and prints the result.
Errors a user can act on (:class:`detservo.errors.DetservoError`) are printed as
one line on stderr with a non-zero exit; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from detservo.errors import DetservoError

app = typer.Typer(
    name="detservo",
    help="From labelled images to a robot that grasps.\n\n"
    "The stages, in order: data, train, eval, export and predict; sim and bench run the servo "
    "on a simulated robot, and perf times every stage. Each command's --help shows its "
    "options and an example.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # help texts are markdown: blank lines separate paragraphs, the lines of one paragraph
    # are joined and rewrapped to the terminal, indented lines are shown as typed
    rich_markup_mode="markdown",
)
data_app = typer.Typer(
    help="Datasets: import, export, validate, split, merge, stats, preview, synth, servo-frames, augment.",
    no_args_is_help=True,
)
app.add_typer(data_app, name="data")

_state = {"debug": False}


@app.callback()
def _root(debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks.")] = False):
    _state["debug"] = debug


MAX_LINES = 50


def _print_report(report, title: str) -> None:
    """Findings as one line each (errors in full up to MAX_LINES), then counts by kind."""
    from rich.table import Table

    from detservo.progress import console

    errors = report.errors
    for f in errors[:MAX_LINES]:
        typer.echo(f.line(), err=True)
    if len(errors) > MAX_LINES:
        typer.echo(
            f"... and {len(errors) - MAX_LINES} more errors (all of them in the --json report)",
            err=True,
        )
    table = Table(title=title)
    table.add_column("severity")
    table.add_column("kind")
    table.add_column("count", justify="right")
    table.add_column("example", overflow="fold")
    for severity in ("warning", "note"):  # errors were printed line by line above
        for kind, count in sorted(report.counts(severity).items()):
            example = next(f for f in report.findings if f.severity == severity and f.kind == kind)
            table.add_row(severity, kind, str(count), f"{example.where}: {example.message}")
    if table.row_count:
        console.print(table)


def _write_json(path: Path | None, data) -> None:
    import json

    from detservo.atomic import atomic_file

    if path is None:
        return
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2), encoding="utf-8")


def _check_range(option: str, value: float | None, lo: float | None, hi: float | None = None):
    """Refuse ``value`` of ``option`` (None: not given) outside [lo, hi], NaN or infinite,
    with one line naming the option; called before a command starts its work."""
    import math

    if value is None:
        return
    if math.isfinite(value) and (lo is None or value >= lo) and (hi is None or value <= hi):
        return
    want = f">= {lo}" if hi is None else f"<= {hi}" if lo is None else f"in [{lo}, {hi}]"
    raise DetservoError(f"{option} must be {want}, got {value}")


def _check_oracle(miss: float, noise: float, false_positives: float, slip: float) -> None:
    """The simulated detector's and drive's options of sim and bench."""
    _check_range("--miss", miss, 0, 1)
    _check_range("--noise", noise, 0)
    _check_range("--false-positives", false_positives, 0)
    _check_range("--slip", slip, 0)


def _check_out(path: Path | None, kind: str = "folder", inputs=(), replaces: bool = True) -> None:
    """Refuse, before a command starts its work, an output that cannot be written or that
    is, contains or lies inside one of ``inputs`` (:func:`detservo.outputs.check_output`;
    ``kind``: "folder", "file" or "new", and ``replaces``, as there)."""
    from detservo.outputs import check_output

    check_output(path, inputs, kind, replaces)


def _dataset_inputs(root: Path | None) -> list[Path]:
    """A canonical dataset and the folders its images really live in, as inputs."""
    from detservo.outputs import dataset_inputs

    return dataset_inputs(root)


def _file_named(value: str | None) -> str | None:
    """An option that names a file or a shipped item (``oracle``, ``coco``, ``paper-100``):
    the value if it names a file (.pt, .onnx, .yaml), else None."""
    return value if value and value.endswith((".pt", ".onnx", ".yaml", ".yml")) else None


@data_app.command("import")
def data_import(
    src: Annotated[
        list[Path],
        typer.Argument(
            help="obj.data / data.yaml (or its folder), a darknet folder of labelled images with its .names file, or COCO .json file(s)."
        ),
    ],
    format: Annotated[str, typer.Option("--format", "-f", help="darknet | yolo | coco")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Canonical dataset folder to create.")],
    images: Annotated[
        Path | None, typer.Option(help="COCO only: the image root (default: the JSON's folder).")
    ] = None,
    skip_bad: Annotated[
        bool, typer.Option("--skip-bad", help="Import the good records; report each skipped one.")
    ] = False,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
    name: Annotated[
        str | None, typer.Option(help="Dataset name (default: OUT's folder name).")
    ] = None,
    json_report: Annotated[
        Path | None, typer.Option("--json", help="Write the import report as JSON.")
    ] = None,
):
    """Import a darknet, YOLO or COCO dataset into a canonical dataset, checking every record.

    Example: `detservo data import build/darknet/x64/data/obj.data --format darknet --out datasets/mine`
    """
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    _check_out(json_report, "file", [*src, images])
    from detservo.datasets.importer import import_dataset
    from detservo.datasets.report import DatasetInvalid

    try:
        report = import_dataset(
            src, format, out, image_root=images, skip_bad=skip_bad, overwrite=overwrite, name=name
        )
    except DatasetInvalid as exc:
        _print_report(exc.report, "import findings")
        _write_json(json_report, exc.report.to_json())
        raise
    _print_report(report, "import findings")
    for f in report.skipped:
        typer.echo(f"skipped: {f.where}: {f.message}", err=True)
    _write_json(json_report, report.to_json())
    st = report.stats
    typer.echo(
        f"imported {st['images_written']} images, {st['annotations']} boxes into {out}"
        + (f" ({len(report.skipped)} records skipped)" if report.skipped else "")
    )


@data_app.command("export")
def data_export(
    dataset: Annotated[Path, typer.Argument(help="Canonical dataset folder.")],
    format: Annotated[str, typer.Option("--format", "-f", help="darknet | yolo | coco")],
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to create.")],
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
):
    """Export a canonical dataset as darknet, YOLO or COCO.

    Example: `detservo data export datasets/mine --format yolo --out /tmp/mine-yolo`
    """
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    from detservo.datasets.exporter import export_dataset

    export_dataset(dataset, format, out, overwrite=overwrite)
    typer.echo(f"wrote {format} dataset to {out}")


@data_app.command("validate")
def data_validate(
    dataset: Annotated[Path, typer.Argument(help="Canonical dataset folder.")],
    json_report: Annotated[
        Path | None, typer.Option("--json", help="Write the report as JSON.")
    ] = None,
):
    """Check a canonical dataset: images, sizes, boxes, ids, paths, duplicates and categories.

    Exits with status 1 when it finds errors.

    Example: `detservo data validate datasets/mine --json report.json`
    """
    _check_out(json_report, "file", [dataset])
    from rich.table import Table

    from detservo.datasets.validate import validate
    from detservo.progress import console

    report = validate(dataset)
    _print_report(report, f"findings in {dataset}")
    table = Table(title=f"dataset {dataset}")
    for key in ("splits", "images", "annotations", "classes"):
        table.add_column(key, justify="right")
    table.add_column("errors", justify="right")
    table.add_column("warnings", justify="right")
    st = report.stats
    table.add_row(
        *(str(st[k]) for k in ("splits", "images", "annotations", "classes")),
        str(len(report.errors)),
        str(len(report.warnings)),
    )
    console.print(table)
    _write_json(json_report, report.to_json())
    if not report.ok:
        typer.echo(f"error: {dataset}: {len(report.errors)} error(s) found", err=True)
        raise typer.Exit(1)
    typer.echo(f"ok: {dataset} is valid ({st['images']} images, {st['annotations']} boxes)")


@data_app.command("split")
def data_split(
    dataset: Annotated[Path, typer.Argument(help="Canonical dataset folder (re-split in place).")],
    val: Annotated[float, typer.Option(help="Fraction of images for val.")] = 0.1,
    test: Annotated[float, typer.Option(help="Fraction of images for test.")] = 0.1,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 0,
    by_folder: Annotated[
        bool,
        typer.Option(
            "--by-folder",
            help="Keep each folder's images in one split (e.g. one robot on one day), "
            "instead of stratifying by class.",
        ),
    ] = False,
):
    """Pool all images and split them into train, val and test, stratified so that every split
    has every class, or whole folders to a split.

    Example: `detservo data split datasets/mine --val 0.1 --test 0.1 --seed 0`
    """
    if dataset.is_dir():  # the annotations are replaced; the images must not be in them
        _check_out(dataset / "annotations", "new", _dataset_inputs(dataset)[1:])
    from detservo.datasets.split import split_dataset

    ds = split_dataset(dataset, val=val, test=test, seed=seed, by_folder=by_folder)
    typer.echo("split " + ", ".join(f"{k}: {len(v)} images" for k, v in ds.splits.items()))
    if by_folder:
        for name, split in ds.splits.items():
            typer.echo(f"  {name}: {', '.join(split.info['folders'])}")
        for name, split in ds.splits.items():
            held = {a["category_id"] for a in split.annotations}
            missing = [c for i, c in enumerate(ds.class_names) if i not in held]
            if missing:
                typer.echo(f"note: {name} holds no {', '.join(missing)}", err=True)


@data_app.command("merge")
def data_merge(
    datasets: Annotated[
        list[Path], typer.Argument(help="Two or more canonical dataset folders, same classes.")
    ],
    out: Annotated[Path, typer.Option("--out", "-o", help="New dataset folder to write.")],
    name: Annotated[
        str | None, typer.Option(help="Name in dataset.yaml (default: OUT's folder name).")
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
):
    """Pool datasets split by split (train with train, val with val) into a new one.

    The classes must agree in names, order and sizes. Images are copied under a folder per
    source, ids renumbered, and dataset.yaml records every source's provenance.

    Example: `detservo data merge datasets/rcll-synth datasets/rcll-synth-level --out datasets/rcll-synth-pool`
    """
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    from detservo.datasets.merge import merge_datasets

    counts = merge_datasets(datasets, out, name=name, overwrite=overwrite)
    typer.echo(f"wrote {out}: " + ", ".join(f"{k}: {v} images" for k, v in counts.items()))


@data_app.command("stats")
def data_stats(
    dataset: Annotated[Path, typer.Argument(help="Canonical dataset folder.")],
    plot: Annotated[
        Path | None, typer.Option(help="Write box size / aspect histograms as PNG.")
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the stats as JSON.")] = False,
):
    """Count images and instances per class and split, with box sizes (sqrt(w h), px) and
    aspects (w/h).

    Example: `detservo data stats datasets/mine --plot stats.png`
    """
    _check_out(plot, "file", [dataset])
    import json

    from rich.table import Table

    from detservo.datasets.canonical import load
    from detservo.datasets.stats import dataset_stats, plot_stats, strip_raw
    from detservo.progress import console

    stats = dataset_stats(load(dataset))
    clean = strip_raw(stats)
    if json_out:
        typer.echo(json.dumps(clean, indent=2))
    else:
        table = Table(title=f"{dataset}")
        for col in (
            "split",
            "class",
            "images",
            "instances",
            "size px min/med/max",
            "aspect min/med/max",
        ):
            table.add_column(col, justify="left" if col in ("split", "class") else "right")
        for split_name, s in clean["splits"].items():
            for k, (name, c) in enumerate(s["classes"].items()):
                sz, asp = c["size_px"], c["aspect"]
                table.add_row(
                    f"{split_name} ({s['images']} img, {s['empty_images']} empty)"
                    if k == 0
                    else "",
                    name,
                    str(c["images"]),
                    str(c["instances"]),
                    "-"
                    if sz["min"] is None
                    else f"{sz['min']:.0f} / {sz['median']:.0f} / {sz['max']:.0f}",
                    "-"
                    if asp["min"] is None
                    else f"{asp['min']:.2f} / {asp['median']:.2f} / {asp['max']:.2f}",
                )
        console.print(table)
    if plot is not None:
        plot_stats(stats, plot)
        typer.echo(f"wrote {plot}", err=json_out)


@data_app.command("preview")
def data_preview(
    dataset: Annotated[Path, typer.Argument(help="Canonical dataset folder.")],
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG to write.")],
    split: Annotated[str | None, typer.Option(help="Split to show (default: the first).")] = None,
    n: Annotated[int, typer.Option(help="Number of images.")] = 16,
    seed: Annotated[int, typer.Option(help="Which images (seeded choice).")] = 0,
    augment: Annotated[
        Path | None, typer.Option(help="Augmentation recipe: show before / after.")
    ] = None,
):
    """Draw a grid of images with their boxes and class names (before and after, with
    --augment).

    Example: `detservo data preview datasets/mine --split train --n 16 --out preview.png`
    """
    _check_range("--n", n, 1)
    _check_out(out, "file", [dataset, augment])
    from detservo.datasets.canonical import load
    from detservo.datasets.preview import preview_images, write_preview

    ds = load(dataset)
    transform = None
    if augment is not None:
        from detservo.augment.pipeline import build_pipeline_for_split

        transform = build_pipeline_for_split(augment, ds[split or next(iter(ds.splits))], seed=seed)
    image = preview_images(ds, split=split, n=n, seed=seed, transform=transform)
    write_preview(out, image)
    typer.echo(f"wrote {out}")


@data_app.command("augment")
def data_augment(
    dataset: Annotated[
        Path, typer.Argument(help="Canonical dataset folder (needs a train split).")
    ],
    recipe: Annotated[Path, typer.Option(help="Augmentation recipe (training/augment-*.yaml).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="New dataset folder to write.")],
    copies: Annotated[int, typer.Option(help="Augmented copies per training image.")] = 4,
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same dataset).")] = 0,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
):
    """Write COPIES augmented copies of each training image; val and test are copied untouched.

    Copy c gets the recipe's c-th rotation (cycling), so --copies 4 with the paper recipe
    gives every image at 0, 90, 180 and 270 degrees.

    Example: `detservo data augment datasets/mine --recipe training/augment-paper.yaml --copies 4 --out datasets/mine-aug`
    """
    _check_range("--copies", copies, 1)
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    from detservo.augment.offline import augment_dataset

    counts = augment_dataset(dataset, recipe, out, copies=copies, seed=seed, overwrite=overwrite)
    typer.echo(f"wrote {out}: " + ", ".join(f"{k}: {v} images" for k, v in counts.items()))


@data_app.command("synth")
def data_synth(
    out: Annotated[Path, typer.Option("--out", "-o", help="New dataset folder to write.")],
    n: Annotated[int, typer.Option("--n", help="Number of images (split train/val/test).")] = 4000,
    seed: Annotated[int, typer.Option(help="Random seed (same seed, same bytes).")] = 0,
    config: Annotated[
        Path | None,
        typer.Option(
            help="Generator config: a YAML path or a shipped name, rcll-synth (the default) "
            "or randomized-synth (a randomized world with generic shapes)."
        ),
    ] = None,
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 2,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
    split: Annotated[
        str | None,
        typer.Option(
            help="Put every image into this one split (e.g. test) instead of the config's."
        ),
    ] = None,
    name: Annotated[
        str | None, typer.Option(help="Dataset name (default: OUT's folder name).")
    ] = None,
):
    """Render a synthetic RCLL dataset (workpiece, conveyor, slide) with ground truth;
    with --config randomized-synth, a randomized world that also labels ball, box,
    cylinder, post and person.

    Example: `detservo data synth --out datasets/rcll-synth --n 4000 --seed 0`
    """
    _check_range("--n", n, 1)
    _check_range("--workers", workers, 1)
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    from detservo.datasets.synth import synthesize

    summary = synthesize(
        out,
        n,
        seed=seed,
        config=config,
        workers=workers,
        overwrite=overwrite,
        split=split,
        name=name,
    )
    splits = ", ".join(f"{k}: {v}" for k, v in summary["splits"].items())
    typer.echo(f"wrote {out}: {summary['images']} images, {summary['boxes']} boxes ({splits})")


@data_app.command("servo-frames")
def data_servo_frames(
    out: Annotated[Path, typer.Option("--out", "-o", help="New dataset folder to write.")],
    n: Annotated[int, typer.Option("--n", help="Number of frames to write.")] = 4000,
    every: Annotated[int, typer.Option(help="Keep every k-th rendered frame.")] = 8,
    seed: Annotated[int, typer.Option(help="First attempt draw (the bench draws 0 and 1).")] = 1000,
    protocol: Annotated[
        list[str] | None,
        typer.Option(
            help="Bench protocol to run attempts of, a shipped name or a YAML path "
            "(repeatable; default: paper-100 and grasping-challenge)."
        ),
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT if it exists.")] = False,
    name: Annotated[
        str | None, typer.Option(help="Dataset name (default: OUT's folder name).")
    ] = None,
):
    """Record what the gripper camera sees in simulated attempts, as a labelled dataset.

    The oracle detector drives bench attempts on rendered frames; every k-th frame is
    written as PNG with its true labels. Whole attempts go to one split (80 / 10 / 10),
    so that neighbouring frames never straddle train and val.

    Example: `detservo data servo-frames --out datasets/rcll-servo-frames --n 4000 --every 8`
    """
    _check_range("--n", n, 1)
    _check_range("--every", every, 1)
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    from detservo.sim.frames import record_servo_frames

    protocols = protocol or ["paper-100", "grasping-challenge"]
    command = "detservo data servo-frames " + " ".join(sys.argv[3:])
    counts = record_servo_frames(
        out,
        n,
        every=every,
        seed=seed,
        protocols=protocols,
        overwrite=overwrite,
        command=command,
        name=name,
    )
    typer.echo(
        f"wrote {out}: {counts['frames']} frames of {counts['attempts']} attempts "
        f"({counts['duplicates']} duplicate frames skipped)"
    )


@app.command("train")
def train_cmd(
    data: Annotated[
        Path, typer.Option("--data", help="Canonical dataset (train split; val for validation).")
    ],
    recipe: Annotated[
        Path | None,
        typer.Option(
            help="Training recipe (YAML). Default: the fast tier's fast.yaml, shipped with "
            "detservo (the same file as training/fast.yaml); with --resume, the run's own."
        ),
    ] = None,
    model: Annotated[
        str | None, typer.Option(help="torchvision detection model name (overrides the recipe).")
    ] = None,
    weights: Annotated[
        str | None,
        typer.Option(
            help="coco | none | a checkpoint (.pt) | an fp32 export (.onnx, card beside it) "
            "of an ssd-raw, points-raw or torchvision-full graph: SSDlite (ssd-raw) and FCOS "
            "(points-raw, or torchvision-full) exports, not INT8 ones (overrides the recipe)."
        ),
    ] = None,
    train: Annotated[
        str | None, typer.Option("--train", help="head | head+neck | all (overrides the recipe).")
    ] = None,
    epochs: Annotated[
        int | None,
        typer.Option(help="Epochs (overrides the recipe; with --resume: train on to this epoch)."),
    ] = None,
    batch_size: Annotated[
        int | None, typer.Option(help="Batch size per process (overrides the recipe).")
    ] = None,
    precision: Annotated[
        str | None, typer.Option(help="fp32 | bf16 | auto (overrides the recipe).")
    ] = None,
    workers: Annotated[
        int | None, typer.Option(help="DataLoader workers (overrides the recipe).")
    ] = None,
    out: Annotated[
        Path | None, typer.Option(help="Run folder (default: runs/RECIPE, the recipe's name).")
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            help="Continue the run in OUT from weights/last.pt, under its saved recipe and "
            "--max-steps: the command that started the run, repeated with --resume, "
            "continues it from any folder (--epochs, --workers and --precision may change; "
            "other changes, an edited augmentation file included, are refused; a finished "
            "run has nothing left to do and exits 0)."
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option(help="With --resume: accept changed training annotations.")
    ] = False,
    max_steps: Annotated[
        int | None,
        typer.Option(
            help="Cap the steps per epoch (smoke tests); part of the run: --resume keeps it "
            "and refuses another value."
        ),
    ] = None,
):
    """Fine-tune a torchvision detector and write its run folder.

    The run folder (--out, default runs/RECIPE) holds config.yaml (the resolved recipe),
    metrics.csv and train_log.jsonl, curves.png and samples.png, and weights/last.pt and
    weights/best.pt. Ctrl-C stops the run (exit 130) and says how to resume it.

    Example: `detservo train --data datasets/rcll-synth --recipe training/fast.yaml --weights none`

    On several GPUs, torchrun runs the same command with the same options:
    `torchrun --nproc-per-node 4 -m detservo.cli train --data ...`
    """
    from detservo.training.loop import TrainingInterrupted
    from detservo.training.loop import train as run_training
    from detservo.training.recipe import DEFAULT_RECIPE, MAX_STEPS, RANGES, load_recipe

    _check_range("--epochs", epochs, *RANGES["epochs"])
    _check_range("--batch-size", batch_size, *RANGES["batch_size"])
    _check_range("--workers", workers, *RANGES["workers"])
    _check_range("--max-steps", max_steps, 1, MAX_STEPS)
    if train is not None and train not in ("head", "head+neck", "all"):
        raise DetservoError(f"--train must be head, head+neck or all, not '{train}'")
    if precision is not None and precision not in ("fp32", "bf16", "auto"):
        raise DetservoError(f"--precision must be fp32, bf16 or auto, not '{precision}'")
    overrides = dict(
        model=model,
        weights=weights,
        train=train,
        epochs=epochs,
        batch_size=batch_size,
        precision=precision,
        workers=workers,
    )
    out = out or Path("runs") / (recipe or DEFAULT_RECIPE).stem
    data_inputs = _dataset_inputs(data)
    _check_out(out, inputs=data_inputs if resume else [*data_inputs, recipe, _file_named(weights)])
    cfg = load_recipe(recipe) if recipe is not None or not resume else None
    if cfg is not None and model is not None:
        try:
            cfg.replace(model=model)
        except DetservoError as exc:
            raise DetservoError(f"--model {model}: {exc.problem}") from None
    try:
        result = run_training(
            data,
            cfg,
            out,
            resume=resume,
            force=force,
            explicit_train=train is not None,
            max_steps_per_epoch=max_steps,
            overrides=overrides,
        )
    except TrainingInterrupted as stop:
        given = {"--max-steps": max_steps, "--force": force}
        if stop.checkpoint is None:
            again = _train_command(data, out, {"--recipe": recipe, **overrides, **given})
            typer.echo(f"{stop.describe()}; start it over with: {again}", err=True)
        else:
            kept = {"--epochs": epochs, "--workers": workers, "--precision": precision}
            again = _train_command(data, out, {**kept, **given, "--resume": True})
            typer.echo(f"{stop.describe()}; resume with: {again}", err=True)
        raise typer.Exit(130) from None
    typer.echo(result.summary())


def _train_command(data: Path, out: Path, options: dict) -> str:
    """``detservo train --data DATA --out OUT`` with the ``options`` given (None: left out;
    True: a flag; a recipe key such as ``batch_size``: its ``--batch-size`` option)."""
    import shlex

    words = ["detservo", "train", "--data", str(data), "--out", str(out)]
    for key, value in options.items():
        if value is None or value is False:
            continue
        flag = key if key.startswith("--") else f"--{key.replace('_', '-')}"
        words += [flag] if value is True else [flag, str(value)]
    return shlex.join(words)


@app.command("eval")
def eval_cmd(
    data: Annotated[Path, typer.Option("--data", help="Canonical dataset with the ground truth.")],
    model: Annotated[
        list[Path] | None,
        typer.Option(
            "--model", "-m", help="Checkpoint (.pt) or exported model (.onnx); repeatable."
        ),
    ] = None,
    predictions: Annotated[
        Path | None,
        typer.Option("--predictions", help="Detections in COCO results format (JSON list)."),
    ] = None,
    split: Annotated[str, typer.Option(help="Split to score against.")] = "test",
    out: Annotated[
        Path | None,
        typer.Option(
            help="Folder for metrics.json, report.md, predictions, PR and confusion PNGs."
        ),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print metrics as JSON.")] = False,
    conventions: Annotated[
        str,
        typer.Option(help="'default' (darknet + COCO) or 'all' (adds VOC-11 and Ultralytics AP)."),
    ] = "default",
    threads: Annotated[
        int | None, typer.Option(help="CPU threads for the models (default: all cores).")
    ] = None,
    repeats: Annotated[int, typer.Option(help="Timed runs for inferences/s (>= 50).")] = 50,
    speed: Annotated[
        bool, typer.Option(help="Measure inferences/s (--no-speed: metrics only).")
    ] = True,
    write_card: Annotated[
        bool, typer.Option("--write-card", help="Store the figures in each ONNX model's card.")
    ] = False,
):
    """Score models on a split, or score a predictions file from any detector.

    For each model, Table 1 side by side: F1, AP per class and mAP at IoU 0.5 and 0.75
    (darknet style first, then COCO), and inferences/s.

    Example: `detservo eval --model runs/fast/weights/best.pt --model export/accurate.onnx --data datasets/rcll-synth --split test --out runs/eval`

    Example: `detservo eval --predictions dets.json --data datasets/mine --conventions all`
    """
    _check_range("--threads", threads, 1)
    _check_out(out, inputs=[*(model or []), predictions, *_dataset_inputs(data)], replaces=False)
    if out is not None and predictions is not None:  # the report keeps a copy of them
        _check_out(out / "predictions.json", "file", [predictions])
    if write_card:
        from detservo.export.card import card_path

        for m in model or []:
            if m.suffix == ".onnx":
                _check_out(card_path(m), "file")
    import json

    from rich.table import Table

    from detservo.evaluation.evaluate_models import evaluate_models, evaluate_predictions_file
    from detservo.evaluation.report import table_rows
    from detservo.progress import console

    if conventions not in ("default", "all"):
        raise DetservoError(f"--conventions must be 'default' or 'all', not '{conventions}'")
    if bool(model) == (predictions is not None):
        raise DetservoError("give --model (one or more) or --predictions, not both or neither")
    if repeats < 50:
        raise DetservoError(f"--repeats must be at least 50, not {repeats}")
    if model:
        result = evaluate_models(
            list(model),
            data,
            split,
            out,
            conventions == "all",
            threads=threads,
            repeats=repeats,
            measure_speed=speed,
        )
    else:
        result = evaluate_predictions_file(predictions, data, split, out, conventions == "all")
    if write_card:
        from detservo.evaluation.evaluate_models import write_card_figures

        for card in write_card_figures(result, data, split):
            typer.echo(f"updated {card}", err=True)
    models = result["models"]
    if json_out:
        typer.echo(json.dumps({"models": models}, indent=2))
    else:
        from detservo.datasets.canonical import load

        names = load(data).class_names
        table = Table(title=f"Table 1 on {data} [{split}] (darknet style first, then COCO)")
        table.add_column("metric")
        for m in models:
            table.add_column(m["name"], justify="right")
        for label, cells in table_rows(models, names):
            table.add_row(label, *cells)
        console.print(table)
        for m in models:
            s = m.get("speed")
            if s:
                typer.echo(
                    f"{m['name']}: {s['ips']:.1f} inferences/s (pre + model + post), "
                    f"{s['model_ips']:.1f} model alone; {s['runtime']}, batch 1, {s['threads']} "
                    f"threads on {s['cpu']}, median of {s['repeats']} runs"
                )
            if m.get("degenerate_boxes"):
                n = m["degenerate_boxes"]
                typer.echo(
                    f"{m['name']}: {n} degenerate box{'' if n == 1 else 'es'} (zero width or "
                    "height) scored as misses"
                )
            for line in m.get("convention_notes", []):
                typer.echo(f"  - {line}")
        from detservo.evaluation.report import int8_comparisons

        for line in int8_comparisons(models):
            typer.echo(line)
        if out:
            typer.echo(f"wrote {out}/report.md, metrics.json, predictions, PR curves, confusion")


@app.command("export")
def export_cmd(
    checkpoint: Annotated[Path, typer.Argument(help="Checkpoint (runs/NAME/weights/best.pt).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="export/NAME.onnx (card: NAME.json).")],
    samples: Annotated[
        Path | None,
        typer.Option(
            help="Images (folder or dataset) for the parity check (default: seeded noise)."
        ),
    ] = None,
    int8: Annotated[
        bool, typer.Option("--int8", help="Also write a static INT8 (QDQ) model NAME-int8.onnx.")
    ] = False,
    calib: Annotated[
        Path | None, typer.Option(help="With --int8: folder of calibration images.")
    ] = None,
    proposals: Annotated[
        int | None,
        typer.Option(
            help="R-CNN only: RPN proposals per image the graph keeps (default: the recipe's "
            "'proposals', else torchvision's 1000); fewer run faster.",
        ),
    ] = None,
    sizes: Annotated[
        Path | None,
        typer.Option(
            help="A dataset.yaml whose class sizes (m) the card takes instead of the "
            "checkpoint's: sizes measured after training (same class names and order).",
        ),
    ] = None,
    box_voting: Annotated[
        float | None,
        typer.Option(
            help="SSD only: average each kept box with the candidates of its class that "
            "overlap it by this IoU (box voting; default: off).",
        ),
    ] = None,
    score_threshold: Annotated[
        float | None,
        typer.Option(
            help="The card's default score floor on the robot (default 0.25): the model's "
            "operating point, e.g. its best-F1 score on val (`detservo eval`).",
        ),
    ] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the card as JSON.")] = False,
    overwrite: Annotated[
        bool,
        typer.Option(help="Replace NAME.onnx and NAME.json (and the INT8 pair) if they exist."),
    ] = False,
):
    """Export a checkpoint to ONNX (opset 17, fixed input) with its card.

    The export fails unless the ONNX model's detections match torch's: the same labels,
    boxes within 1 px and scores within 1e-3.

    Example: `detservo export runs/fast/weights/best.pt --out export/fast.onnx --samples datasets/rcll-synth/images`
    """
    _check_range("--proposals", proposals, 1)
    _check_range("--score-threshold", score_threshold, 0.001, 0.999)
    _check_out(out, "file")
    import json

    from detservo.export.onnx_export import check_outputs, export_checkpoint

    if int8 and calib is None:
        raise DetservoError("--int8 needs --calib DIR (images to calibrate on)")
    for path in check_outputs(out, overwrite, int8=int8):
        _check_out(path, "file", [checkpoint, samples, calib, sizes])
    card = export_checkpoint(
        checkpoint,
        out,
        samples=samples,
        proposals=proposals,
        overwrite=overwrite,
        sizes=sizes,
        box_voting_iou=box_voting,
        score_threshold=score_threshold,
    )
    cards = [card]
    if int8:
        from detservo.export.quantize import quantize_export

        cards.append(quantize_export(out, calib))
    if json_out:
        typer.echo(json.dumps(cards if int8 else card, indent=2))
    for c in cards:
        p = c["parity"]
        head = f"wrote {out.parent / c['onnx']} and {c['name']}.json ({c['graph']}, {c['input']['width']} x {c['input']['height']})"
        q = c.get("quantisation")
        if q is None:
            typer.echo(
                f"{head}; parity with torch on {p['images']} frames, {p['detections_compared']} "
                f"detections: max box diff {p['max_box_diff_px']:.2g} px, max score diff "
                f"{p['max_score_diff']:.2g}",
                err=json_out,
            )
        else:
            sp = q["speed"]
            typer.echo(
                f"{head}; INT8 calibrated on {q['calibration']['images']} images, float kept for "
                f"{q['kept_float']}; {sp['int8']['ips']:.1f} vs {sp['fp32']['ips']:.1f} fp32 "
                f"inferences/s at {sp['threads']} threads (x{sp['speedup']:.2f}); score mAP "
                "change with detservo eval --model both",
                err=json_out,
            )
    unsized = [c["name"] for c in card["classes"] if c["width"] is None or c["height"] is None]
    if unsized:
        typer.echo(
            f"note: no physical size for {', '.join(unsized)}: detection works, the servo "
            "cannot triangulate these; add width/height (m) to the dataset.yaml and export "
            "again with --sizes DATASET.yaml",
            err=True,
        )


@app.command("predict")
def predict_cmd(
    sources: Annotated[list[Path], typer.Argument(help="Images, folders of images or videos.")],
    model: Annotated[Path, typer.Option("--model", "-m", help="Exported model (.onnx + card).")],
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Folder for drawn images + detections.json.")
    ],
    score: Annotated[
        float | None, typer.Option(help="Score threshold (default: the card's).")
    ] = None,
    threads: Annotated[int | None, typer.Option(help="CPU threads (default: all cores).")] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace OUT, whole, if it exists.")] = False,
):
    """Run an exported model on images, folders or videos.

    Writes each frame with its boxes drawn, under OUT as the sources lie relative to their
    common folder (a/img.jpg and b/img.jpg stay apart; shot.png is drawn as shot.png.jpg;
    a video's frames go to CLIP.mp4/frame_000000.jpg ...), and detections.json (per frame
    its source, drawn image and boxes xyxy in its pixels). Sources that do not exist or
    are of an unknown type are refused before any work; an image or video that cannot be
    decoded is skipped, named on stderr and recorded in detections.json with its error.

    OUT is written as one folder when the run ends; one that exists is refused unless
    --overwrite replaces it whole. OUT must not be, contain or lie inside a source (write
    it beside the image folder).

    Example: `detservo predict --model export/fast.onnx shots/ clip.mp4 --out runs/predict`
    """
    _check_range("--score", score, 0, 1)
    _check_range("--threads", threads, 1)
    _check_out(out, "new")  # the writer itself refuses an output over its inputs
    from detservo.export.predict import predict_sources

    summary = predict_sources(
        model, sources, out, score_threshold=score, threads=threads, overwrite=overwrite
    )
    for source, problem in summary["skipped"]:
        typer.echo(f"skipped: {source}: {problem}", err=True)
    skipped = len(summary["skipped"])
    if summary["frames"] == 0:
        raise DetservoError(
            f"no frame could be read ({skipped} sources skipped; see detections.json)", where=out
        )
    typer.echo(
        f"wrote {summary['frames']} frames, {summary['detections']} detections to {out} "
        "(detections.json)" + (f"; {skipped} sources skipped" if skipped else "")
    )


@app.command("perf")
def perf(
    out: Annotated[Path | None, typer.Option(help="Also write the rows as JSON.")] = None,
    group: Annotated[
        list[str] | None, typer.Option("--group", "-g", help="Only these groups (repeatable).")
    ] = None,
    quick: Annotated[bool, typer.Option(help="Smaller, faster runs (for a smoke test).")] = False,
):
    """Run the project's benchmarks and print one table (medians, thread counts named).

    Example: `detservo perf --group datasets --out perf.json`
    """
    _check_out(out, "file")
    from rich.table import Table

    from detservo import perf as perf_mod
    from detservo.progress import console

    rows = perf_mod.run(group, quick=quick)
    info = perf_mod.machine_info()
    table = Table(title=f"detservo perf on {info['cpu']} ({info['cores']} cores)")
    for col in ("group", "benchmark", "value", "unit", "threads", "detail"):
        table.add_column(col, justify="right" if col in ("value", "threads") else "left")
    for r in rows:
        table.add_row(r.group, r.name, f"{r.value:.4g}", r.unit, str(r.threads), r.detail)
    console.print(table)
    _write_json(out, perf_mod.rows_to_json(rows))


RobotOption = Annotated[
    str | None,
    typer.Option(help="Robot YAML (camera, limits, offsets) or a shipped name; default robotino."),
]
ScoreOption = Annotated[
    float | None,
    typer.Option(help="Score threshold of the exported model (default: its card's)."),
]


LatencyOption = Annotated[
    float | None,
    typer.Option(
        "--latency",
        help="Seconds from a frame's exposure to its detections reaching the servo "
        "(transport + the detector's own time); given, it replaces the profile's "
        "latency.seconds and any --fault latency.seconds (default: the profile's).",
    ),
]
CompensationOption = Annotated[
    bool | None,
    typer.Option(
        "--latency-compensation/--no-latency-compensation",
        help="The servo triangulates a late frame with the pose of its exposure; given, "
        "it replaces the profile's latency.compensation (default: the profile's).",
        show_default=False,
    ),
]
ProfileOption = Annotated[
    str,
    typer.Option(
        "--profile",
        help="Fault profile: a shipped name (ideal: no fault; realistic: a Robotino-class "
        "robot) or a profile YAML. Each attempt draws its faults from its seed.",
    ),
]
FaultOption = Annotated[
    list[str] | None,
    typer.Option(
        "--fault",
        help="Set one fault on top of the profile, SECTION.KEY=VALUE, VALUE a number (fixed) "
        "or lo,hi (drawn per attempt), e.g. camera.mount_pitch_deg=1 or "
        "map.machine_xy_m=-0.03,0.03; repeatable, applied in order.",
    ),
]


def _checked_sim_profile(
    out, model, robot, protocol, profile, oracle, score, latency, faults, compensation
):
    """The profile sim and bench run under (--fault settings on top, then --latency /
    --[no-]latency-compensation), after the checks both make before their work: the
    oracle's options (miss, noise, false_positives, slip), --score, --latency and the
    output folder against every file it reads."""
    from detservo.sim.profile import load_profile

    _check_oracle(*oracle)
    _check_range("--score", score, 0, 1)
    _check_range("--latency", latency, 0)
    inputs = [_file_named(model), _file_named(robot), _file_named(protocol), _file_named(profile)]
    _check_out(out, inputs=inputs, replaces=False)
    return load_profile(profile, faults or ()).with_latency(latency, compensation)


@app.command("sim")
def sim_cmd(
    model: Annotated[
        str, typer.Option("--model", "-m", help="Exported model (.onnx) or 'oracle'.")
    ],
    task: Annotated[str, typer.Option(help="ACTION:MACHINE:PLACE, e.g. pick:C-BS:output.")],
    start: Annotated[int, typer.Option(help="Start pose index of the protocol (0-9).")] = 0,
    seed: Annotated[int, typer.Option(help="Seed of every random part.")] = 0,
    out: Annotated[Path | None, typer.Option(help="Folder for sim.json, plots, video.")] = None,
    video: Annotated[bool, typer.Option(help="Write the camera video (needs --out).")] = False,
    gif: Annotated[bool, typer.Option(help="Video as GIF instead of MP4.")] = False,
    method: Annotated[str, typer.Option(help="vs or open-loop.")] = "vs",
    protocol: Annotated[str, typer.Option(help="Protocol whose start poses/layout to use.")] = (
        "paper-100"
    ),
    miss: Annotated[float, typer.Option(help="Oracle miss probability.")] = 0.0,
    noise: Annotated[float, typer.Option(help="Oracle box noise, px (std).")] = 0.0,
    false_positives: Annotated[float, typer.Option(help="Oracle false positives per frame.")] = 0.0,
    slip: Annotated[float, typer.Option(help="Base slip (relative std per axis).")] = 0.0,
    render: Annotated[bool, typer.Option(help="Oracle on rendered frames.")] = False,
    robot: RobotOption = None,
    score: ScoreOption = None,
    latency: LatencyOption = None,
    latency_compensation: CompensationOption = None,
    profile: ProfileOption = "ideal",
    fault: FaultOption = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
):
    """Run one simulated grasping attempt and print its outcome, time and transitions.

    With --out it writes sim.json (with the profile and the faults drawn) and PNG plots,
    with --video also the camera video.

    Example: `detservo sim --model oracle --task pick:C-BS:output --start 3 --out runs/sim --video`
    """
    prof = _checked_sim_profile(
        out,
        model,
        robot,
        protocol,
        profile,
        (miss, noise, false_positives, slip),
        score,
        latency,
        fault,
        latency_compensation,
    )
    import json

    from detservo.sim.attempt import run_sim

    res, paths = run_sim(
        model,
        task,
        start,
        seed,
        out,
        video,
        method,
        protocol,
        miss,
        noise,
        false_positives,
        slip,
        render,
        "gif" if gif else "mp4",
        robot,
        score,
        profile=prof,
    )
    if json_out:
        d = res.to_json()
        d.pop("trace")
        typer.echo(json.dumps(d, indent=2))
        return
    typer.echo(
        f"{res.task} from start {start} ({method}, profile {prof.label}): "
        f"{'SUCCESS' if res.success else 'FAILURE'} ({res.outcome}) in {res.time_s:.1f} s"
    )
    for tr in res.transitions:
        typer.echo(f"  {tr['t']:6.2f} s  {tr['from']} -> {tr['to']}: {tr['reason']}")
    for p in paths:
        typer.echo(f"wrote {p}")


@app.command("bench")
def bench_cmd(
    model: Annotated[
        str, typer.Option("--model", "-m", help="Exported model (.onnx) or 'oracle'.")
    ],
    method: Annotated[str, typer.Option(help="vs, open-loop or both.")] = "both",
    attempts: Annotated[int | None, typer.Option(help="Only the first N attempts.")] = None,
    out: Annotated[Path | None, typer.Option(help="Folder for CSV, JSON, table, Figure 5.")] = None,
    protocol: Annotated[str, typer.Option(help="paper-100, grasping-challenge or a YAML path.")] = (
        "paper-100"
    ),
    seed: Annotated[int, typer.Option(help="Seed of the whole bench.")] = 0,
    workers: Annotated[
        int | None, typer.Option(help="Parallel processes (default: cores).")
    ] = None,
    miss: Annotated[float, typer.Option(help="Oracle miss probability.")] = 0.0,
    noise: Annotated[float, typer.Option(help="Oracle box noise, px (std).")] = 0.0,
    false_positives: Annotated[float, typer.Option(help="Oracle false positives per frame.")] = 0.0,
    slip: Annotated[float, typer.Option(help="Base slip (relative std per axis).")] = 0.0,
    render: Annotated[bool, typer.Option(help="Oracle on rendered frames (slower).")] = False,
    robot: RobotOption = None,
    score: ScoreOption = None,
    latency: LatencyOption = None,
    latency_compensation: CompensationOption = None,
    profile: ProfileOption = "ideal",
    fault: FaultOption = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the results as JSON.")] = False,
):
    """Run the paper's protocol on the simulator, for visual servoing and the open-loop baseline.

    Prints the profile and the results table (successes, mean and median time per task kind);
    with --out it writes attempts.csv, results.json (with the profile and the faults each
    attempt drew), results.md and the Figure 5 PNG. Both methods meet the same faults.

    Example: `detservo bench --model oracle --miss 0.3 --noise 3 --slip 0.1 --out runs/bench`

    Example: `detservo bench --model oracle --profile realistic --fault camera.mount_pitch_deg=1`
    """
    _check_range("--attempts", attempts, 1)
    _check_range("--workers", workers, 1)
    prof = _checked_sim_profile(
        out,
        model,
        robot,
        protocol,
        profile,
        (miss, noise, false_positives, slip),
        score,
        latency,
        fault,
        latency_compensation,
    )
    import json

    from detservo.progress import make_progress
    from detservo.sim import bench as bm

    methods = {"both": bm.METHODS, "vs": ("vs",), "open-loop": ("open-loop",)}.get(method)
    if methods is None:
        raise DetservoError(f"--method must be vs, open-loop or both, got {method!r}")
    proto = bm.load_protocol(protocol)
    cfg = bm.bench_config(miss, noise, false_positives, slip, render)
    with make_progress() as prog:
        task_id = prog.add_task(f"bench {proto.name}", total=None)

        def progress(done, total):
            prog.update(task_id, completed=done, total=total)

        results = bm.run_bench(
            proto,
            methods,
            cfg,
            model,
            attempts,
            workers,
            seed,
            progress,
            robot=robot,
            score=score,
            profile=prof,
        )
    detector, lat = bm.detector_info(model, score), bm.latency_info(cfg, prof)
    info = prof.info(seed)
    paths = bm.write_outputs(out, proto, results, detector, lat, info) if out is not None else []
    if json_out:
        typer.echo(json.dumps(bm.results_json(proto, results, detector, lat, info), indent=2))
        return
    typer.echo(bm.profile_line(info))
    typer.echo(bm.table_markdown(results))
    if proto.mode == "chain":
        for m, rows in results.items():
            typer.echo(
                f"{m}: total time {sum(r['time_s'] for r in rows):.1f} s, "
                f"{sum(r['success'] for r in rows)}/{len(rows)} tasks succeeded"
            )
    for p in paths:
        typer.echo(f"wrote {p}")


@app.command("ros2")
def ros2_cmd(
    model: Annotated[
        str,
        typer.Option(
            "--model",
            "-m",
            help="Exported model (.onnx) run on the camera topics, or 'external': "
            "detections come on detections_in.",
        ),
    ],
    robot: RobotOption = None,
    config: Annotated[
        Path | None,
        typer.Option(help="Topics, frames and QoS (YAML) laid over the shipped node.yaml."),
    ] = None,
    domain: Annotated[
        int | None, typer.Option(help="DDS domain id, 0-232 (default: $ROS_DOMAIN_ID, else 0).")
    ] = None,
    transport: Annotated[
        str, typer.Option(help="dds (Cyclone DDS), rclpy (a ROS 2 install) or auto.")
    ] = "auto",
    duration: Annotated[
        float | None, typer.Option(help="Stop after this many seconds (default: run on).")
    ] = None,
    score: ScoreOption = None,
    print_config: Annotated[
        bool, typer.Option("--print-config", help="Print the shipped node.yaml and exit.")
    ] = False,
):
    """Run the servo as a ROS 2 node: camera, odometry, gripper joint states and task
    requests in; cmd_vel, goal_pose, gripper commands, detections, target pose, state and
    result out (topics in --print-config).

    The node speaks DDS as rmw_cyclonedds_cpp does, so a ROS 2 graph on Cyclone DDS in the
    same domain sees it without a ROS install here; with --transport rclpy (auto: when
    rclpy imports) it runs as an rclpy node.

    Example: `detservo ros2 --model export/ssdlite-rcll.onnx --domain 7`, then
    `ros2 topic pub --once /servo/task std_msgs/msg/String "{data: '{task: pick:C-BS:output, machine: [-1.5, 1.475, 0.0]}'}"`
    """
    import os

    _check_range("--score", score, 0, 1)
    _check_range("--duration", duration, 0)
    if transport not in ("auto", "dds", "rclpy"):
        raise DetservoError(f"--transport must be auto, dds or rclpy, not {transport!r}")
    try:
        from detservo.ros2.config import default_config_path, load_node_config
        from detservo.ros2.node import build_node
        from detservo.ros2.rclpy_node import rclpy_available
    except ImportError as exc:
        raise DetservoError(
            f"the ros2 extra is not installed ({exc.name} missing): pip install 'detservo[ros2]'"
        ) from None
    if print_config:
        typer.echo(default_config_path().read_text(encoding="utf-8"), nl=False)
        return
    if domain is None:
        env = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
        if not env.isdigit():
            raise DetservoError(f"ROS_DOMAIN_ID must be a number 0-232, got {env!r}")
        domain = int(env)
    if not 0 <= domain <= 232:
        raise DetservoError(f"--domain must be 0-232, got {domain}")
    if model != "external" and not model.endswith(".onnx"):
        raise DetservoError(f"--model must be an exported .onnx or 'external', got {model!r}")
    cfg = load_node_config(config)
    if transport == "rclpy" and not rclpy_available():
        raise DetservoError("--transport rclpy: rclpy does not import (source a ROS 2 install)")
    use_rclpy = transport == "rclpy" or (transport == "auto" and rclpy_available())
    node = build_node(cfg, robot, model, score, log=lambda line: typer.echo(line, err=True))
    typer.echo(
        f"detservo ros2: {'rclpy' if use_rclpy else 'Cyclone DDS'}, domain {domain}, "
        f"task requests on /{cfg.topics.task.name}",
        err=True,
    )
    if use_rclpy:
        from detservo.ros2.rclpy_node import spin_rclpy

        spin_rclpy(node, cfg, domain, duration)
        return
    import time

    from detservo.ros2.dds import node_endpoints, spin

    ends = node_endpoints(cfg, domain)
    spin(node, ends, until=None if duration is None else time.monotonic() + duration)


@app.command("calibrate")
def calibrate_cmd(
    model: Annotated[Path, typer.Option("--model", "-m", help="Exported model (.onnx).")],
    attempts: Annotated[int, typer.Option(help="Simulated attempts to measure in.")] = 30,
    seed: Annotated[int, typer.Option(help="First attempt draw (the bench draws 0 and 1).")] = 1000,
    protocol: Annotated[str, typer.Option(help="paper-100, grasping-challenge or a YAML path.")] = (
        "paper-100"
    ),
    max_depth: Annotated[
        float, typer.Option(help="Pairs whose object is at most this far (m) count.")
    ] = 0.35,
    min_pairs: Annotated[int, typer.Option(help="Fewer pairs than this: class not measured.")] = 50,
    class_: Annotated[
        list[str] | None,
        typer.Option(
            "--class",
            help="A class whose ratio the card takes (repeatable; default the robot's "
            "workpiece class).",
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option(help="Folder for calibration.json and the PNG.")
    ] = None,
    robot: RobotOption = None,
):
    """Measure the model's box-width bias in the robot's own frames and write it into its card.

    Runs simulated attempts with the model driving (uncalibrated), pairs each model box with
    the object's true box, and writes the median width ratio over the pairs within
    --max-depth into the card's `calibration` block, for the robot's workpiece class unless
    --class names others (all are measured and printed). The robot's Detector then divides
    each box's width by its class's ratio (`detservo eval` scores the raw boxes).

    Example: `detservo calibrate --model export/ssdlite-rcll.onnx --out runs/calibrate`
    """
    _check_range("--attempts", attempts, 1)
    _check_range("--max-depth", max_depth, 0)
    _check_range("--min-pairs", min_pairs, 1)
    _check_out(out, inputs=[model, _file_named(robot), _file_named(protocol)], replaces=False)
    from detservo.export.card import card_path
    from detservo.progress import make_progress
    from detservo.sim.calibrate import calibrate, check_request

    check_request(model, max_depth, min_pairs, class_, robot, protocol, attempts)
    _check_out(card_path(model), "file")  # the calibration is written into the card
    command = "detservo calibrate " + " ".join(sys.argv[2:])
    with make_progress() as prog:
        task_id = prog.add_task("calibrate", total=attempts)
        block = calibrate(
            model,
            attempts,
            seed,
            protocol,
            max_depth,
            min_pairs,
            out,
            command,
            on_attempt=lambda done, task, outcome: prog.update(task_id, completed=done),
            classes=class_,
            robot=robot,
        )
    for name, r in block["measured"].items():
        shown = "not measured" if r is None else f"{r:.4f}"
        taken = "" if r is None or block["width_ratio"][name] is not None else ", not applied"
        typer.echo(f"{name}: width ratio {shown} ({block['pairs'][name]} pairs{taken})")
    typer.echo(f"wrote the calibration into {card_path(model)}")


def main(argv: list[str] | None = None) -> int:
    """Console entry point: run the app, turning DetservoError into one line + exit 1."""
    try:
        code = app(args=argv, prog_name="detservo", standalone_mode=False)
    except DetservoError as exc:
        if _state["debug"]:
            raise
        typer.echo(f"error: {exc}", err=True)
        return 1
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 130
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        return 130
    except OSError as exc:  # a write outside the atomic helpers: a full disk, a read-only one
        from detservo.outputs import WRITE_ONLY_ERRNOS

        if _state["debug"] or exc.errno not in WRITE_ONLY_ERRNOS:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        typer.echo(f"error: {where}cannot be written ({exc.strerror})", err=True)
        return 1
    except typer.TyperException as exc:  # usage errors (bad option, missing argument)
        if not hasattr(exc, "show"):
            raise
        ctx = getattr(exc, "ctx", None)
        if ctx is None or type(exc).__name__ == "NoArgsIsHelpError":
            exc.show()  # the help text of a command given without arguments
        else:  # one line, as for every other error; the exit code stays the usage one (2)
            typer.echo(
                f"error: {ctx.command_path}: {exc.format_message().rstrip('.')} "
                f"(see '{ctx.command_path} --help')",
                err=True,
            )
        return getattr(exc, "exit_code", 2)
    return code if isinstance(code, int) else 0


if __name__ == "__main__":
    sys.exit(main())
