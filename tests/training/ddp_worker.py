"""Run by test_distributed under torchrun: train a few steps, write this rank's weight hash."""

import hashlib
import os
import sys
from pathlib import Path

from detservo.config import from_dict
from detservo.training.loop import train
from detservo.training.recipe import TrainRecipe

data, out = Path(sys.argv[1]), Path(sys.argv[2])
recipe = from_dict(
    TrainRecipe,
    {
        "model": "ssdlite320_mobilenet_v3_large",
        "weights": "none",
        "epochs": 1,
        "batch_size": 2,
        "workers": 0,
        "precision": "fp32",
        "channels_last": False,
        "schedule": {"warmup_iters": 1},
    },
)
result = train(data, recipe, out / "run", max_steps_per_epoch=2)
digest = hashlib.sha256()
for key, value in sorted(result.model.state_dict().items()):
    digest.update(key.encode())
    digest.update(value.detach().cpu().contiguous().numpy().tobytes())
(out / f"rank{os.environ['RANK']}.sha").write_text(digest.hexdigest())
