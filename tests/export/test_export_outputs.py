"""`detservo export` never replaces an existing NAME.onnx or NAME.json without
--overwrite: it refuses before any work, and a file that appears while it runs is
left as it is."""

from __future__ import annotations

import pytest

from detservo.atomic import APPEARED
from detservo.errors import DetservoError
from detservo.export import onnx_export
from detservo.export.card import read_card, sha256_file


@pytest.fixture
def no_work(monkeypatch):
    """Make loading the checkpoint (the export's first step) fail the test."""
    from detservo.export import torch_model

    def refuse(*a, **k):
        raise AssertionError("the export started its work")

    monkeypatch.setattr(torch_model, "load_torch_model", refuse)


def test_export_refuses_an_existing_onnx_or_card_before_any_work(
    exported, ssd_checkpoint, cli, no_work
):
    path, _ = exported
    card = path.with_suffix(".json")
    before = path.read_bytes(), card.read_bytes()
    r = cli("export", ssd_checkpoint, "--out", path)
    assert r.code == 1
    assert r.error_lines == [f"error: {path}: output exists (pass --overwrite to replace it)"]
    assert (path.read_bytes(), card.read_bytes()) == before
    # the card alone is enough to refuse: it would be replaced
    other = path.with_name("other.onnx")
    other.with_suffix(".json").write_text("{}")
    r = cli("export", ssd_checkpoint, "--out", other)
    assert r.error_lines == [
        f"error: {other.with_suffix('.json')}: output exists (pass --overwrite to replace it)"
    ]
    assert not other.exists() and other.with_suffix(".json").read_text() == "{}"
    # with --int8, the INT8 pair is checked too
    fresh = path.with_name("fresh.onnx")
    path.with_name("fresh-int8.onnx").write_bytes(b"x")
    r = cli("export", ssd_checkpoint, "--out", fresh, "--int8", "--calib", path.parent)
    assert r.error_lines == [
        f"error: {path.with_name('fresh-int8.onnx')}: output exists (pass --overwrite to "
        "replace it)"
    ]
    assert not fresh.exists()


def test_an_output_that_appears_during_the_export_is_kept_and_overwrite_replaces(
    exported, ssd_checkpoint, monkeypatch
):
    """Another writer's NAME.onnx that lands while the export traces is left untouched
    (the export fails, writing nothing); with overwrite the export replaces it and writes
    a card that matches the file. Tracing is stood in by a copy of an exported graph,
    and the parity check by a fixed result, to keep the test fast."""
    from detservo.export.parity import ParityResult

    path, _ = exported
    graph = path.read_bytes()
    out = path.with_name("raced.onnx")

    def trace(model, kind, w, h, tmp):
        tmp.write_bytes(graph)
        if not out.exists():
            out.write_bytes(b"the other writer's model")

    monkeypatch.setattr(onnx_export, "trace_to_onnx", trace)
    monkeypatch.setattr(onnx_export, "check_parity", lambda *a: ParityResult(1, 0, 0.0, 0.0))
    with pytest.raises(DetservoError) as info:
        onnx_export.export_checkpoint(ssd_checkpoint, out)
    assert str(info.value) == f"{out}: {APPEARED}"
    assert out.read_bytes() == b"the other writer's model"
    assert not out.with_suffix(".json").exists()
    assert sorted(p.name for p in out.parent.iterdir()) == sorted(
        ["fast.json", "fast.onnx", out.name]
    )

    card = onnx_export.export_checkpoint(ssd_checkpoint, out, overwrite=True)
    assert out.read_bytes() != b"the other writer's model"
    assert card["sha256"] == sha256_file(out)
    assert read_card(out.with_suffix(".json"))["sha256"] == card["sha256"]


def test_sizes_measured_after_training_go_into_the_card_and_the_graph(
    ssd_checkpoint, cli, tmp_path
):
    from detservo.datasets.toy import TOY_CLASSES
    from detservo.export.runtime import OnnxModel

    spec = tmp_path / "dataset.yaml"
    lines = [
        f"  - {{name: {n}, width: 0.{i + 1}, height: 0.0{i + 1}}}"
        for i, n in enumerate(TOY_CLASSES)
    ]
    spec.write_text("name: toy\nclasses:\n" + "\n".join(lines) + "\n")
    out = tmp_path / "sized.onnx"
    r = cli("export", ssd_checkpoint, "--out", out, "--sizes", spec)
    assert r.code == 0, r.err
    expected = [
        {"name": n, "width": 0.1 * (i + 1), "height": 0.01 * (i + 1)}
        for i, n in enumerate(TOY_CLASSES)
    ]
    for got, want in zip(read_card(out.with_suffix(".json"))["classes"], expected, strict=True):
        assert got["name"] == want["name"]
        assert got["width"] == pytest.approx(want["width"])
        assert got["height"] == pytest.approx(want["height"])
    # the sealed copy in the graph agrees, so the runtime accepts the card
    assert OnnxModel(out).card["classes"][2]["width"] == pytest.approx(0.3)
    unsized = tmp_path / "unsized.yaml"
    unsized.write_text("name: toy\nclasses:\n" + "".join(f"  - name: {n}\n" for n in TOY_CLASSES))
    r = cli("export", ssd_checkpoint, "--out", tmp_path / "unsized.onnx", "--sizes", unsized)
    assert r.code == 0 and "note: no physical size for " + ", ".join(TOY_CLASSES) in r.err
    renamed = tmp_path / "renamed.yaml"
    renamed.write_text(spec.read_text().replace(TOY_CLASSES[0], "cone"))
    r = cli("export", ssd_checkpoint, "--out", tmp_path / "r.onnx", "--sizes", renamed)
    assert r.code == 1 and len(r.error_lines) == 1
    assert str(renamed) in r.err and "are not the model's" in r.err
    assert not (tmp_path / "r.onnx").exists()
