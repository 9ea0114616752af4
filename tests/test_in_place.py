"""Writers refuse an output that is, contains or lies inside one of their inputs.

One shared check (:func:`detservo.outputs.check_not_in_place`); the CLI cases run each
writer with ``--overwrite`` on tiny data, where a missing check deletes the source, and
compare the source's files and bytes before and after.
"""

import os
from pathlib import Path

import pytest

from detservo.errors import DetservoError
from detservo.outputs import check_not_in_place, in_place_problem

AUGMENT = Path(__file__).resolve().parents[1] / "training" / "augment-paper.yaml"


def _snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (or ``root`` itself), by relative path, with its bytes."""
    if root.is_file():
        return {root.name: root.read_bytes()}
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def _one_line(r, out, source) -> None:
    assert r.code == 1
    assert r.error_lines == [
        f"error: {out}: the output {problem(out, source)} the input {source}; write it "
        "elsewhere (beside the input is fine)"
    ], r.err
    assert "Traceback" not in r.err


def problem(out, source) -> str:
    return in_place_problem(out, source)


# the check itself


def test_an_output_that_is_the_input_folder_or_file(tmp_path):
    folder = tmp_path / "ds"
    folder.mkdir()
    (folder / "a.jpg").write_bytes(b"x")
    assert in_place_problem(folder, folder) == "is"
    assert in_place_problem(tmp_path / "ds" / ".." / "ds", folder) == "is"
    assert in_place_problem(folder / "a.jpg", folder / "a.jpg") == "is"


def test_an_output_that_contains_an_input(tmp_path):
    image = tmp_path / "ds" / "images" / "a.jpg"
    image.parent.mkdir(parents=True)
    image.write_bytes(b"x")
    assert in_place_problem(tmp_path / "ds", image) == "contains"
    assert in_place_problem(tmp_path, image.parent) == "contains"


def test_an_output_inside_an_input_folder(tmp_path):
    (tmp_path / "ds").mkdir()
    assert in_place_problem(tmp_path / "ds" / "new" / "deeper", tmp_path / "ds") == "lies inside"


def test_links_are_followed_both_ways(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "a.jpg").write_bytes(b"x")
    link = tmp_path / "link"
    link.symlink_to(real)
    assert in_place_problem(link, real) == "is"  # the output is a link to the input
    assert in_place_problem(link / "sub", real) == "lies inside"
    assert in_place_problem(real, link) == "is"  # the input given through a link
    # an input that is a link in the output folder: replacing the folder deletes the link
    shots = tmp_path / "shots"
    shots.mkdir()
    (shots / "a.jpg").symlink_to(real / "a.jpg")
    assert in_place_problem(shots, shots / "a.jpg") == "contains"


def test_an_output_beside_an_input_is_allowed(tmp_path):
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "data.json").write_text("{}")
    assert in_place_problem(tmp_path / "ds-aug", tmp_path / "ds") is None
    assert in_place_problem(tmp_path / "ds2", tmp_path / "ds") is None  # a shared prefix
    assert in_place_problem(tmp_path / "ds" / "other.json", tmp_path / "ds" / "data.json") is None
    assert in_place_problem(tmp_path / "elsewhere", tmp_path / "ds" / "data.json") is None
    check_not_in_place(tmp_path / "ds-aug", [tmp_path / "ds", None, "oracle"])


def test_the_refusal_names_the_output_and_the_input(tmp_path):
    (tmp_path / "ds").mkdir()
    with pytest.raises(DetservoError) as info:
        check_not_in_place(tmp_path / "ds", [tmp_path / "other", tmp_path / "ds"])
    assert str(info.value) == (
        f"{tmp_path / 'ds'}: the output is the input {tmp_path / 'ds'}; write it elsewhere "
        "(beside the input is fine)"
    )


# every dataset writer the issue names, through the CLI, with --overwrite


def test_import_refuses_to_write_over_its_darknet_folder(toy_darknet, cli):
    folder = toy_darknet.parent  # obj.data, obj.names, obj/ with images and labels
    before = _snapshot(folder)
    r = cli("data", "import", folder, "--format", "darknet", "--out", folder, "--overwrite")
    _one_line(r, folder, folder)
    assert _snapshot(folder) == before


def test_import_refuses_an_output_holding_the_images_obj_data_lists(toy_darknet, cli):
    """obj.data lies beside the output, its images inside it: caught from the records."""
    images = toy_darknet.parent / "obj"
    before = _snapshot(toy_darknet.parent)
    r = cli("data", "import", toy_darknet, "--format", "darknet", "--out", images, "--overwrite")
    assert r.code == 1 and len(r.error_lines) == 1
    assert r.error_lines[0].startswith(f"error: {images}: the output contains the input ")
    assert _snapshot(toy_darknet.parent) == before


def test_import_refuses_an_output_inside_its_source(toy_darknet, cli):
    folder = toy_darknet.parent
    out = folder / "canonical"
    r = cli("data", "import", folder, "--format", "darknet", "--out", out)
    _one_line(r, out, folder)
    assert not out.exists()


def test_augment_refuses_to_write_over_its_dataset(canonical, cli):
    before = _snapshot(canonical)
    r = cli("data", "augment", canonical, "--recipe", AUGMENT, "--out", canonical, "--overwrite")
    _one_line(r, canonical, canonical)
    assert _snapshot(canonical) == before


def test_export_refuses_to_write_over_its_dataset(canonical, cli):
    before = _snapshot(canonical)
    for fmt in ("yolo", "darknet", "coco"):
        r = cli("data", "export", canonical, "--format", fmt, "--out", canonical, "--overwrite")
        _one_line(r, canonical, canonical)
    inside = canonical / "yolo"
    r = cli("data", "export", canonical, "--format", "yolo", "--out", inside)
    _one_line(r, inside, canonical)
    assert _snapshot(canonical) == before


def test_export_writes_beside_its_dataset(canonical, cli):
    out = canonical.parent / f"{canonical.name}-yolo"
    r = cli("data", "export", canonical, "--format", "yolo", "--out", out)
    assert r.code == 0, r.err
    assert (out / "data.yaml").is_file()


def test_merge_refuses_an_output_that_is_or_holds_a_source(canonical, tmp_path, cli):
    from detservo.datasets.importer import import_dataset
    from detservo.datasets.toy import write_toy_darknet

    second = tmp_path / "pool" / "second"
    import_dataset(write_toy_darknet(tmp_path / "dark2", n=6, seed=11), "darknet", second)
    before = _snapshot(second)
    r = cli("data", "merge", canonical, second, "--out", second, "--overwrite")
    _one_line(r, second, second)
    r = cli("data", "merge", canonical, second, "--out", tmp_path / "pool", "--overwrite")
    _one_line(r, tmp_path / "pool", second)
    assert _snapshot(second) == before


def test_a_symlinked_output_is_the_source_it_points_to(canonical, tmp_path, cli):
    link = tmp_path / "link"
    link.symlink_to(canonical)
    before = _snapshot(canonical)
    r = cli("data", "export", canonical, "--format", "yolo", "--out", link / "yolo")
    _one_line(r, link / "yolo", canonical)
    assert _snapshot(canonical) == before


def test_synth_refuses_an_output_holding_its_config(tmp_path, cli):
    from detservo.datasets.synth import DEFAULT_CONFIG

    folder = tmp_path / "cfg"
    folder.mkdir()
    config = folder / "synth.yaml"
    config.write_bytes(DEFAULT_CONFIG.read_bytes())
    r = cli("data", "synth", "--out", folder, "--n", "1", "--config", config, "--overwrite")
    _one_line(r, folder, config)
    assert config.read_bytes() == DEFAULT_CONFIG.read_bytes()


def test_report_files_inside_the_source_are_refused(canonical, cli):
    """--json and --plot outputs are checked against the inputs too."""
    before = _snapshot(canonical)
    r = cli("data", "stats", canonical, "--plot", canonical / "stats.png")
    _one_line(r, canonical / "stats.png", canonical)
    r = cli("data", "validate", canonical, "--json", canonical / "annotations" / "train.json")
    _one_line(r, canonical / "annotations" / "train.json", canonical)
    assert _snapshot(canonical) == before


# the other writers: the check runs before any model is loaded or attempt simulated


def test_train_refuses_a_run_folder_inside_its_dataset(canonical, cli):
    recipe = Path(__file__).resolve().parents[1] / "training" / "fast.yaml"
    out = canonical / "run"
    r = cli("train", "--data", canonical, "--recipe", recipe, "--weights", "none", "--out", out)
    _one_line(r, out, canonical)
    assert not out.exists()


def test_eval_refuses_an_out_inside_its_dataset(canonical, tmp_path, cli):
    predictions = tmp_path / "dets.json"
    predictions.write_text("[]")
    out = canonical / "eval"
    r = cli("eval", "--predictions", predictions, "--data", canonical, "--out", out)
    _one_line(r, out, canonical)
    assert not out.exists()


def test_sim_and_bench_refuse_an_out_that_is_the_model(tmp_path, cli):
    """They add report files to --out: a folder holding the model is fine, the model is not."""
    folder = tmp_path / "export"
    folder.mkdir()
    model = folder / "m.onnx"
    model.write_bytes(b"not loaded: refused before")
    for args in (("sim", "--task", "pick:C-BS:output"), ("bench", "--attempts", "1")):
        r = cli(*args, "--model", model, "--out", model)
        _one_line(r, model, model)
        r = cli(*args, "--model", model, "--out", folder)
        assert r.code == 1 and "the output contains" not in r.err  # refused for the model
    assert sorted(p.name for p in folder.iterdir()) == ["m.onnx"]
    assert model.read_bytes() == b"not loaded: refused before"


def test_export_refuses_to_write_its_model_over_the_samples(ssd_checkpoint, tmp_path, cli):
    samples = tmp_path / "samples"
    samples.mkdir()
    out = samples / "m.onnx"
    r = cli("export", ssd_checkpoint, "--out", out, "--samples", samples)
    _one_line(r, out, samples)
    assert list(samples.iterdir()) == []
    checkpoint = tmp_path / "weights" / "best.pt"
    checkpoint.parent.mkdir()
    checkpoint.write_bytes(ssd_checkpoint.read_bytes())
    r = cli("export", checkpoint, "--out", checkpoint.with_suffix(".onnx"))
    assert r.code == 0, r.err  # beside the checkpoint


# every file a reader opens is an input (label files, names file, image lists)


def _yolo_copy(canonical, cli) -> Path:
    """``canonical`` exported as YOLO beside it; returns the folder holding data.yaml."""
    folder = canonical.parent / "yolo"
    assert cli("data", "export", canonical, "--format", "yolo", "--out", folder).code == 0
    return folder


def test_import_refuses_an_output_holding_the_yolo_label_files(canonical, cli):
    folder = _yolo_copy(canonical, cli)
    labels = folder / "labels"
    first_label = next(labels.rglob("*.txt"))
    before = _snapshot(folder)
    r = cli(
        "data", "import", folder / "data.yaml", "--format", "yolo", "--out", labels, "--overwrite"
    )
    assert r.code == 1 and len(r.error_lines) == 1, r.err
    assert r.error_lines[0].startswith(f"error: {labels}: the output contains the input {labels}")
    assert first_label.is_file()
    assert _snapshot(folder) == before


def _darknet_by_the_images_rule(obj_data: Path) -> Path:
    """Move the toy's images to data/images/ and their labels to data/labels/ (the
    darknet images -> labels rule), the lists naming the images; returns the labels folder."""
    data = obj_data.parent
    (data / "images").mkdir()
    (data / "labels").mkdir()
    for image in sorted((data / "obj").glob("*.jpg")):
        image.rename(data / "images" / image.name)
        image.with_suffix(".txt").rename(data / "labels" / f"{image.stem}.txt")
    (data / "obj").rmdir()
    for key in ("train", "valid"):
        listing = data / f"{key}.txt"
        listing.write_text(listing.read_text().replace("data/obj/", "data/images/"))
    return data / "labels"


def test_import_refuses_an_output_holding_darknet_labels_by_the_images_rule(toy_darknet, cli):
    labels = _darknet_by_the_images_rule(toy_darknet)
    before = _snapshot(toy_darknet.parent)
    r = cli("data", "import", toy_darknet, "--format", "darknet", "--out", labels, "--overwrite")
    first = sorted(labels.iterdir())[0]
    assert r.code == 1 and len(r.error_lines) == 1, r.err
    assert r.error_lines[0].startswith(f"error: {labels}: the output contains the input {labels}/")
    assert first.is_file() and _snapshot(toy_darknet.parent) == before


def test_import_refuses_an_output_holding_the_names_or_list_files(toy_darknet, cli):
    """obj.data names its names file and image lists in folders of their own."""
    root = toy_darknet.parent.parent
    (root / "meta").mkdir()
    (root / "lists").mkdir()
    (toy_darknet.parent / "obj.names").rename(root / "meta" / "obj.names")
    for key in ("train", "valid"):
        (toy_darknet.parent / f"{key}.txt").rename(root / "lists" / f"{key}.txt")
    toy_darknet.write_text(
        "classes = 3\ntrain = lists/train.txt\nvalid = lists/valid.txt\nnames = meta/obj.names\n"
    )
    before = _snapshot(root)
    for folder, first in (("meta", "obj.names"), ("lists", "train.txt")):
        out = root / folder
        r = cli("data", "import", toy_darknet, "--format", "darknet", "--out", out, "--overwrite")
        _one_line(r, out, out / first)
    assert _snapshot(root) == before
    out = root / "canonical"
    r = cli("data", "import", toy_darknet, "--format", "darknet", "--out", out)
    assert r.code == 0, r.err  # the layout itself imports


# files an input refers to


def test_augment_refuses_an_output_that_is_the_recipes_cutmix_folder(canonical, tmp_path, cli):
    import yaml

    textures = tmp_path / "tex"
    textures.mkdir()
    (textures / "t.png").write_bytes((canonical / "dataset.yaml").read_bytes())  # never read
    recipe = yaml.safe_load(AUGMENT.read_text())
    recipe["cutmix"]["folder"] = str(textures)
    path = tmp_path / "rec.yaml"
    path.write_text(yaml.safe_dump(recipe))
    before = _snapshot(textures)
    args = ("data", "augment", canonical, "--recipe", path, "--copies", "1", "--overwrite")
    _one_line(cli(*args, "--out", textures), textures, textures)
    inside = textures / "aug"
    _one_line(cli(*args, "--out", inside), inside, textures)
    assert _snapshot(textures) == before


def test_synth_refuses_an_output_holding_a_layout_of_its_config(tmp_path, cli):
    import yaml

    from detservo.datasets.synth import DEFAULT_CONFIG

    layouts = tmp_path / "layouts"
    layouts.mkdir()
    shipped = DEFAULT_CONFIG.parents[1] / "worlds" / "grasping-challenge.yaml"
    (layouts / "field.yaml").write_bytes(shipped.read_bytes())
    config = yaml.safe_load(DEFAULT_CONFIG.read_text())
    config["spec"] = str(DEFAULT_CONFIG.parent / config["spec"])
    config["layouts"] = ["layouts/field.yaml"]
    path = tmp_path / "synth.yaml"
    path.write_text(yaml.safe_dump(config))
    r = cli("data", "synth", "--out", layouts, "--n", "1", "--config", path, "--overwrite")
    _one_line(r, layouts, layouts / "field.yaml")
    assert (layouts / "field.yaml").read_bytes() == shipped.read_bytes()


def test_predict_refuses_an_output_holding_an_image_linked_from_its_folder(
    canonical, tmp_path, cli
):
    pictures = tmp_path / "pictures"
    pictures.mkdir()
    image = next((canonical / "images").rglob("*.jpg"))
    (pictures / "a.jpg").write_bytes(image.read_bytes())
    shots = tmp_path / "shots"
    shots.mkdir()
    (shots / "a.jpg").symlink_to(pictures / "a.jpg")
    model = tmp_path / "m.onnx"
    model.write_bytes(b"not loaded: refused before")
    before = _snapshot(pictures)
    r = cli("predict", "--model", model, shots, "--out", pictures, "--overwrite")
    _one_line(r, pictures, shots / "a.jpg")
    assert _snapshot(pictures) == before


# a link inside a dataset that points outward


def _images_moved_out(canonical: Path) -> tuple[Path, Path, Path]:
    """A copy of ``canonical`` whose images/ is a link to a folder beside it; returns the
    copy, the real image folder and the resolved folder of its first image."""
    import shutil

    copy = canonical.parent / "linked"
    shutil.copytree(canonical, copy)
    real = canonical.parent / "realimgs"
    (copy / "images").rename(real)
    (copy / "images").symlink_to(Path("..") / "realimgs")
    first = next(p for p in sorted(real.rglob("*")) if p.is_file())
    return copy, real, Path(os.path.realpath(first.parent))


def test_a_dataset_whose_images_link_outward_guards_them(canonical, cli):
    recipe = Path(__file__).resolve().parents[1] / "training" / "fast.yaml"
    copy, real, folder = _images_moved_out(canonical)
    before = _snapshot(real)
    runs = [
        ("data", "export", copy, "--format", "yolo", "--out", real, "--overwrite"),
        (
            "data",
            "augment",
            copy,
            "--recipe",
            AUGMENT,
            "--copies",
            "1",
            "--out",
            real,
            "--overwrite",
        ),
        ("data", "merge", canonical, copy, "--out", real, "--overwrite"),
        ("train", "--data", copy, "--recipe", recipe, "--weights", "none", "--out", real),
    ]
    for args in runs:
        r = cli(*args)
        _one_line(r, real, folder)
    out = folder / "eval"
    predictions = canonical.parent / "dets.json"
    predictions.write_text("[]")
    r = cli("eval", "--predictions", predictions, "--data", copy, "--split", "val", "--out", out)
    _one_line(r, out, folder)
    assert _snapshot(real) == before and not out.exists()


def test_split_refuses_to_replace_annotations_holding_its_images(canonical, cli):
    """images/ links into annotations/: re-splitting would replace the images."""
    import shutil

    annotations = canonical / "annotations"
    for entry in (canonical / "images").iterdir():
        shutil.move(entry, annotations / entry.name)
    (canonical / "images").rmdir()
    (canonical / "images").symlink_to("annotations")
    before = _snapshot(annotations)
    r = cli("data", "split", canonical)
    assert r.code == 1 and len(r.error_lines) == 1, r.err
    assert r.error_lines[0].startswith(
        f"error: {annotations}: the output contains the input {os.path.realpath(annotations)}/"
    )
    assert _snapshot(annotations) == before


# writers that add report files to a folder may be given one that holds an input


def test_eval_writes_its_report_into_a_folder_holding_its_inputs(canonical, tmp_path, cli):
    folder = tmp_path / "work"
    folder.mkdir()
    predictions = folder / "dets.json"
    predictions.write_text("[]")
    args = ("eval", "--predictions", predictions, "--data", canonical, "--split", "val")
    r = cli(*args, "--out", folder)
    assert r.code == 0, r.err
    assert predictions.read_text() == "[]" and (folder / "metrics.json").is_file()
    r = cli(*args, "--out", predictions)
    _one_line(r, predictions, predictions)  # the output is the input: still refused
    report_copy = folder / "predictions.json"  # the name of the report's copy of them
    report_copy.write_text("[]\n")
    r = cli(
        "eval", "--predictions", report_copy, "--data", canonical, "--split", "val", "--out", folder
    )
    _one_line(r, report_copy, report_copy)
    assert report_copy.read_text() == "[]\n"


def test_replacing_writers_still_refuse_an_output_holding_an_input(canonical, tmp_path, cli):
    recipe = Path(__file__).resolve().parents[1] / "training" / "fast.yaml"
    holder = canonical.parent
    r = cli("train", "--data", canonical, "--recipe", recipe, "--weights", "none", "--out", holder)
    _one_line(r, holder, canonical)
    r = cli("data", "export", canonical, "--format", "coco", "--out", holder, "--overwrite")
    _one_line(r, holder, canonical)
    assert (canonical / "dataset.yaml").is_file()
