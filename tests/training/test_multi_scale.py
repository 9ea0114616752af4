"""Multi-scale training: each step's shorter side is drawn from the recipe's range, the
recipe's input_size comes back for everything else, and a resumed run draws the same."""

import pytest
import torch

from detservo.errors import ConfigError
from detservo.training.dfl_detector import NAME
from detservo.training.loop import train
from detservo.training.multi_scale import MultiScale, scales
from detservo.training.recipe import load_recipe
from detservo.training.registry import build_model

from .test_training import SSD, TINY_RECIPE, recipe


def test_the_sizes_are_the_range_in_steps_of_32_and_each_is_drawn():
    assert scales(224, 352) == [224, 256, 288, 320, 352]
    ms = MultiScale(build_model(NAME, 3, 288), 224, 352, seed=0)
    drawn = [ms.size_at(t) for t in range(200)]
    assert set(drawn) == {224, 256, 288, 320, 352}
    assert drawn == [
        MultiScale(build_model(NAME, 3, 288), 224, 352, 0).size_at(t) for t in range(200)
    ]
    assert drawn != [
        MultiScale(build_model(NAME, 3, 288), 224, 352, 1).size_at(t) for t in range(200)
    ]


def test_a_portrait_frame_is_resized_to_the_drawn_shorter_side_then_the_input_comes_back():
    model = build_model(NAME, 3, 288).train()
    ms = MultiScale(model, 224, 352, seed=0)
    frame = [torch.rand(3, 800, 608)]
    for step in range(6):
        with ms.at(step) as s:
            batch, _ = model.transform(frame)
            # shorter side 608 -> s; the cap round(4 s / 3) on 800 does not bind (800 / 608 < 4 / 3)
            assert batch.image_sizes == [(int(800 * s / 608), s)]
    assert (model.transform.min_size, model.transform.max_size) == ((288,), 384)
    model.eval()
    batch, _ = model.transform(frame)
    assert batch.image_sizes == [(int(800 * 288 / 608), 288)]


def test_the_input_comes_back_when_the_step_fails():
    model = build_model(NAME, 3, 288)
    with pytest.raises(RuntimeError), MultiScale(model, 224, 352, 0).at(0):
        raise RuntimeError("diverged")
    assert (model.transform.min_size, model.transform.max_size) == ((288,), 384)


@pytest.mark.parametrize(
    "keys, message",
    [
        ({"model": SSD, "input_size": 320, "multi_scale": [256, 384]}, "its input is fixed"),
        ({"model": NAME, "input_size": 416, "multi_scale": [224, 352]}, "must contain input_size"),
        ({"model": NAME, "input_size": 288, "multi_scale": [224, 340]}, "multiple of 32"),
        ({"model": NAME, "input_size": 288, "multi_scale": [0, 352]}, "multi_scale low"),
    ],
)
def test_a_multi_scale_the_model_cannot_take_is_refused_in_one_line(tmp_path, keys, message):
    import yaml

    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump({**TINY_RECIPE, **keys}))
    with pytest.raises(ConfigError, match=message) as info:
        load_recipe(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_run_trains_at_the_drawn_sizes_validates_at_its_input_and_resumes_alike(tiny, tmp_path):
    """The tiny images are 128 x 96: the shorter side 96 goes to s at step t (each batch's
    images padded to a multiple of 32), validation to input_size; the run resumed after
    its first epoch ends with the weights of the run that was not stopped."""
    seen: list[int] = []

    def record(module, args):
        seen.append(args[0].shape[-2])  # the padded batch's height

    ms = {"model": NAME, "input_size": 64, "multi_scale": [32, 128], "bn_batches": 0}
    hook = torch.nn.modules.module.register_module_forward_pre_hook(
        lambda m, a: record(m, a) if type(m).__name__ == "Backbone" else None
    )
    try:
        straight = train(tiny, recipe(epochs=2, **ms), tmp_path / "a", max_steps_per_epoch=2)
    finally:
        hook.remove()
    drawn = MultiScale(build_model(NAME, 2, 64), 32, 128, seed=0)
    pad = [drawn.size_at(t) for t in range(4)]  # multiples of 32: no padding
    # per epoch: two training steps at their drawn sizes, then one validation batch at 64
    assert seen == [pad[0], pad[1], 64, pad[2], pad[3], 64]
    assert len(set(pad)) > 1
    run = tmp_path / "b"
    train(tiny, recipe(epochs=1, **ms), run, max_steps_per_epoch=2)
    resumed = train(tiny, recipe(epochs=2, **ms), run, resume=True, max_steps_per_epoch=2)
    a, b = straight.model.state_dict(), resumed.model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
