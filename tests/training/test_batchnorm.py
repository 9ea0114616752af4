"""Precise BatchNorm, and end to end: eval mode must see what training learnt."""

import shutil

import pytest
import torch

from detservo.config import from_dict
from detservo.datasets.importer import import_dataset
from detservo.datasets.toy import write_toy_darknet
from detservo.training.batchnorm import recalibrate_batchnorm
from detservo.training.loop import train
from detservo.training.recipe import TrainRecipe


class Tiny(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.bn = torch.nn.BatchNorm2d(2, momentum=0.03)
        self.frozen_bn = torch.nn.BatchNorm2d(2)

    def forward(self, images, targets):
        x = torch.stack(images)
        return self.frozen_bn(self.bn(x))


def test_recalibration_is_the_plain_average_of_batch_statistics():
    torch.manual_seed(0)
    model = Tiny()
    batches = [
        ([torch.randn(2, 3, 3) * (k + 1) + k for _ in range(4)], [{}] * 4, None) for k in range(3)
    ]
    frozen_before = model.frozen_bn.running_mean.clone()
    used = recalibrate_batchnorm(
        model, batches, [model.frozen_bn], torch.device("cpu"), max_batches=10
    )
    assert used == 3
    means = [torch.stack(b[0]).mean(dim=(0, 2, 3)) for b in batches]
    variances = [torch.stack(b[0]).var(dim=(0, 2, 3), unbiased=True) for b in batches]
    assert torch.allclose(model.bn.running_mean, torch.stack(means).mean(0), atol=1e-6)
    assert torch.allclose(model.bn.running_var, torch.stack(variances).mean(0), atol=1e-5)
    assert model.bn.momentum == 0.03  # restored
    assert torch.equal(model.frozen_bn.running_mean, frozen_before)  # frozen layers untouched


@pytest.mark.slow
def test_a_tiny_overfit_is_found_again_in_eval_mode(tmp_path):
    """Train on 5 images and validate on the same 5: eval-mode mAP must follow the low loss.
    (Without precise BN, bn_batches: 0, this stays near 0 while the loss falls.)"""
    obj = write_toy_darknet(tmp_path / "src", n=10, seed=1, size=(320, 240), val_fraction=0.5)
    import_dataset(obj, "darknet", tmp_path / "ds", workers=1)
    ds = tmp_path / "ds"
    shutil.copy(ds / "annotations" / "train.json", ds / "annotations" / "val.json")
    recipe = from_dict(
        TrainRecipe,
        {
            "model": "ssdlite320_mobilenet_v3_large",
            "weights": "none",
            "epochs": 40,
            "batch_size": 5,
            "workers": 0,
            "precision": "fp32",
            "channels_last": False,
            "optimizer": {"name": "adamw", "lr": 0.001, "weight_decay": 0.0},
            "schedule": {"warmup_iters": 10},
            "val_every": 40,
            "patience": 1000,
            "sample_images": 1,
        },
    )
    result = train(ds, recipe, tmp_path / "run")
    assert result.history[-1]["loss"] < result.history[0]["loss"] / 3
    assert result.best_map50 > 0.9, result.history[-1]
