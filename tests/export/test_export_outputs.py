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
