"""Running a torchvision detector over a split: detections in the COCO results format."""

from __future__ import annotations

import torch
import torch.utils.data

from detservo.datasets.canonical import Split
from detservo.training.data import DetectionDataset, collate


@torch.inference_mode()
def predict_split(
    model: torch.nn.Module,
    split: Split,
    device: torch.device,
    batch_size: int = 8,
    workers: int = 0,
    autocast_dtype: torch.dtype | None = None,
) -> list[dict]:
    """Detections ``{"image_id", "category_id", "bbox": xywh, "score"}`` for every image.

    torchvision returns boxes in the input image's pixels, labels with background 0;
    the category id is label - 1.
    """
    was_training = model.training
    model.eval()
    loader = torch.utils.data.DataLoader(
        DetectionDataset(split), batch_size=batch_size, num_workers=workers, collate_fn=collate
    )
    out = []
    for images, _, ids in loader:
        images = [im.to(device) for im in images]
        if autocast_dtype is not None:
            with torch.autocast(device.type, dtype=autocast_dtype):
                results = model(images)
        else:
            results = model(images)
        for image_id, res in zip(ids, results, strict=True):
            boxes = res["boxes"].float().cpu()
            for box, label, score in zip(
                boxes.tolist(), res["labels"].tolist(), res["scores"].float().tolist(), strict=True
            ):
                x0, y0, x1, y1 = box
                if x1 > x0 and y1 > y0:
                    out.append(
                        {
                            "image_id": image_id,
                            "category_id": label - 1,
                            "bbox": [x0, y0, x1 - x0, y1 - y0],
                            "score": score,
                        }
                    )
    model.train(was_training)
    return out
