"""Writers refuse an output that is, contains or lies inside one of their inputs.

One shared check (:func:`detservo.outputs.check_not_in_place`); the CLI cases run each
writer with ``--overwrite`` on tiny data, where a missing check deletes the source, and
compare the source's files and bytes before and after.
"""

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


def test_sim_and_bench_refuse_an_out_holding_the_model(tmp_path, cli):
    folder = tmp_path / "export"
    folder.mkdir()
    model = folder / "m.onnx"
    model.write_bytes(b"not loaded: refused before")
    r = cli("sim", "--model", model, "--task", "pick:C-BS:output", "--out", folder)
    _one_line(r, folder, model)
    r = cli("bench", "--model", model, "--attempts", "1", "--out", folder)
    _one_line(r, folder, model)
    assert sorted(p.name for p in folder.iterdir()) == ["m.onnx"]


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
