"""An R-CNN's inference proposal count (recipe key ``proposals``, ``detservo export
--proposals``): the RPN hands exactly that many boxes per image to the box head, other
models and counts under 1 are refused."""

from __future__ import annotations

import pytest
import torch

from detservo.errors import ConfigError, DetservoError
from detservo.training.registry import build_model, inference_proposals, set_inference_limits
from tests.training.test_training import recipe

RCNN = "fasterrcnn_mobilenet_v3_large_fpn"
SSD = "ssdlite320_mobilenet_v3_large"


@torch.no_grad()
def _rpn_boxes(model: torch.nn.Module, image: torch.Tensor) -> torch.Tensor:
    images, _ = model.transform([image])
    boxes, _ = model.rpn(images, model.backbone(images.tensors))
    return boxes[0]


def test_proposals_is_the_rpns_box_count_per_image_at_inference():
    torch.manual_seed(0)
    rcnn = build_model(RCNN, 3, 240).eval()
    image = torch.rand(3, 240, 320, generator=torch.Generator().manual_seed(1))
    assert inference_proposals(rcnn) == 1000  # torchvision's builder
    full = _rpn_boxes(rcnn, image)
    set_inference_limits(rcnn, 0.001, 100, proposals=50)
    assert inference_proposals(rcnn) == 50
    few = _rpn_boxes(rcnn, image)
    assert len(few) == 50 < len(full)
    set_inference_limits(rcnn, 0.001, 100)  # None keeps the count set before
    assert inference_proposals(rcnn) == 50


def test_proposals_are_refused_for_ssd_models_and_under_one():
    ssd = build_model(SSD, 3, 320)
    assert inference_proposals(ssd) is None
    with pytest.raises(DetservoError, match="R-CNN models only"):
        set_inference_limits(ssd, 0.001, 100, proposals=50)
    with pytest.raises(DetservoError, match="must be >= 1"):
        set_inference_limits(build_model(RCNN, 3, 96), 0.001, 100, proposals=0)
    with pytest.raises(ConfigError, match=r"proposals must be in \[1, 100000\]"):
        recipe(model=RCNN, proposals=0)
