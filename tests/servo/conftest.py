"""Fixtures of the servo tests: a private copy of the shipped model."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

SHIPPED = Path(__file__).resolve().parents[2] / "export" / "ssdlite-rcll.onnx"


@pytest.fixture
def shipped_copy(tmp_path):
    """A private copy of the shipped ONNX file and its card: (onnx path, card path, card)."""
    onnx_path = tmp_path / SHIPPED.name
    shutil.copy(SHIPPED, onnx_path)
    shutil.copy(SHIPPED.with_suffix(".json"), onnx_path.with_suffix(".json"))
    card_file = onnx_path.with_suffix(".json")
    return onnx_path, card_file, json.loads(card_file.read_text())
