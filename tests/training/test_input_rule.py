"""The input rule by hand: the median box's sqrt(w h) at the input against two strides."""

from detservo.training.input_rule import input_rule_note, resize_scale
from detservo.training.recipe import TrainRecipe


class _Split:
    """Three 608 x 800 portrait frames with boxes of sqrt(w h) 20, 30 and 40 px."""

    def __init__(self):
        self.images = [{"id": k, "width": 608, "height": 800} for k in (1, 2, 3)]
        self.boxes = {1: [[0, 0, 20, 20]], 2: [[5, 5, 45, 20]], 3: [[0, 0, 40, 40]]}

    def __len__(self):
        return len(self.images)

    def annotations_of(self, image_id):
        return [{"bbox": b} for b in self.boxes[image_id]]


def test_the_scale_keeps_the_aspect_and_the_longer_side_within_four_thirds():
    recipe = TrainRecipe(model="dfl_mobilenet_v3_large_pan", input_size=288)
    assert resize_scale(recipe, 800, 608) == 288 / 608  # 288 x 379, the longer side under 384
    assert resize_scale(recipe, 1000, 400) == 384 / 1000  # the longer side caps it


def test_the_note_names_the_median_and_the_smallest_input_that_meets_the_rule():
    split = _Split()
    # median sqrt(w h) 30 px; at 288 on 608 wide: 30 * 288 / 608 = 14.2 px < 16
    recipe = TrainRecipe(model="dfl_mobilenet_v3_large_pan", input_size=288)
    note = input_rule_note(recipe, split)
    assert note.startswith("median box 14.2 px at input_size 288 (finest stride 8")
    # 320: 15.8 px, still short; 352: 17.4 px
    assert note.endswith("below it; input_size 352 meets it")
    ok = input_rule_note(TrainRecipe(model="dfl_mobilenet_v3_large_pan", input_size=352), split)
    assert (
        ok == "median box 17.4 px at input_size 352 (finest stride 8; the input rule asks >= 16 px)"
    )
    assert input_rule_note(TrainRecipe(model="ssdlite320_mobilenet_v3_large"), split) is None
