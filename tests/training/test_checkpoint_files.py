"""Checkpoint files that are not checkpoints, damaged ones and incomplete ones: each is one
line naming the file (never a traceback), and only a pickle that needs code is called one
that would run code."""

from __future__ import annotations

import numpy as np
import pytest

from detservo.errors import DetservoError

torch = pytest.importorskip("torch")

from detservo.training.checkpoint import FORMAT, load_checkpoint, save_checkpoint  # noqa: E402

COMPLETE = {
    "model": {"w": torch.ones(2)},
    "model_name": "ssdlite320_mobilenet_v3_large",
    "num_classes": 1,
    "input_size": 320,
    "spec": {"name": "one", "classes": [{"name": "disc"}]},
}


def _refusal(path, **kw) -> str:
    with pytest.raises(DetservoError) as info:
        load_checkpoint(path, **kw)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    return message.removeprefix(f"{path}: ")


def test_empty_random_and_damaged_files_are_not_checkpoints(tmp_path):
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    assert _refusal(empty) == "not a checkpoint: the file is empty"

    noise = np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes()
    rand = tmp_path / "random.pt"
    rand.write_bytes(b"\x13" + noise)
    assert _refusal(rand) == (
        "not a checkpoint: neither a zip archive (torch.save's format) nor a pickle; "
        "another kind of file, or corrupt"
    )
    # random bytes after a pickle's first byte: torch reads them, and they are not code
    rand.write_bytes(b"\x80" + noise)
    message = _refusal(rand)
    assert message.startswith("not a checkpoint, or a corrupt one: its pickle data is unreadable")
    assert "run code" not in message

    whole = tmp_path / "whole.pt"
    save_checkpoint(whole, COMPLETE)
    cut = tmp_path / "cut.pt"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    assert _refusal(cut) == (
        "not a checkpoint, or a corrupt one (PytorchStreamReader failed reading zip archive: "
        "failed finding central directory)"
    )


def test_a_checkpoint_with_missing_or_mistyped_keys_is_refused(tmp_path):
    path = tmp_path / "c.pt"
    torch.save({"format": FORMAT}, path)
    assert _refusal(path) == (
        "checkpoint lacks model, model_name, num_classes, input_size, spec (a detservo "
        "checkpoint has model, model_name, num_classes, input_size and spec)"
    )
    for key, value, field, problem in (
        ("num_classes", "3", "num_classes", "an integer >= 1, not '3'"),
        ("input_size", True, "input_size", "an integer >= 1, not True"),
        ("model", {}, "model", "a non-empty dict of tensors"),
        ("spec", {"classes": "disc"}, "spec", "a dataset spec with a list of named classes"),
        ("num_classes", 2, "spec", "2 classes (num_classes), it has 1"),
    ):
        torch.save({"format": FORMAT, **COMPLETE, key: value}, path)
        assert _refusal(path) == f"checkpoint field {field} must be {problem}"
    save_checkpoint(path, COMPLETE)
    assert load_checkpoint(path)["num_classes"] == 1
    # weights alone are not what a resumed run needs
    assert _refusal(path, resume=True) == (
        "checkpoint lacks optimizer, epoch, step, best_map, stale, history, rng, recipe: it holds "
        "weights, not the training state a resumed run needs (detservo train writes it to "
        "weights/last.pt)"
    )


def test_export_of_a_broken_checkpoint_is_one_line_and_writes_nothing(tmp_path, cli):
    path = tmp_path / "empty.pt"
    path.write_bytes(b"")
    out = tmp_path / "m.onnx"
    r = cli("export", path, "--out", out)
    assert r.code == 1 and r.error_lines == [f"error: {path}: not a checkpoint: the file is empty"]
    assert "Traceback" not in r.err and sorted(p.name for p in tmp_path.iterdir()) == ["empty.pt"]
    # tensors that do not fit the model the checkpoint names
    torch.save({"format": FORMAT, **COMPLETE}, path)
    r = cli("export", path, "--out", out)
    assert r.code == 1 and r.error_lines == [
        f"error: {path}: checkpoint weights do not fit a ssdlite320_mobilenet_v3_large with 1 "
        "classes at input 320: tensors 406 missing (first: backbone.features.0.0.0.weight), "
        "1 unexpected (first: w)"
    ]
    assert not out.exists()
