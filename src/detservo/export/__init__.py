"""detservo.export: ONNX export, parity check, INT8, the handoff card (robot-side contract).

torch-free at import: :mod:`.card` and :mod:`.runtime` are what the robot side uses;
:mod:`.onnx_export`, :mod:`.graph`, :mod:`.torch_model` need torch (the ``train`` extra).
"""

from pathlib import Path

SHIPPED_MODEL = Path("export/ssdlite-rcll.onnx")
"""The default model (fast tier) with its card beside it, relative to the repository root."""
