"""detservo.export: ONNX export, parity check, INT8, the handoff card (see DESIGN.md).

torch-free at import: :mod:`.card` and :mod:`.runtime` are what the robot side uses;
:mod:`.onnx_export`, :mod:`.graph`, :mod:`.torch_model` need torch (the ``train`` extra).
"""
