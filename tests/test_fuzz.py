"""Fuzz: random and mutated inputs to every parser and loader fail only as DetservoError.

Each test starts from a valid input (a darknet, YOLO or COCO source, a canonical
dataset's annotations, a predictions file, the shipped card, a recipe, the shipped
robot file), mutates it (tokens a hostile user would type spliced into the text; values
of JSON and YAML documents replaced by arbitrary ones, deleted or wrapped), and feeds
it to the loader. The input may be fine (then the loader works) or bad (then it raises
:class:`~detservo.errors.DetservoError` with a one-line message, and the CLI exits 1);
any other exception fails the test, and hypothesis shrinks it to a minimal input.

The examples are derandomized, so CI sees the same inputs on every run; a local run
with ``DETSERVO_FUZZ_SEED=N`` draws others, ``DETSERVO_FUZZ_EXAMPLES=N`` more of them.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from detservo.cli import main
from detservo.datasets.toy import write_toy_darknet
from detservo.errors import DetservoError

from .datasets.test_import_yolo_coco import make_coco, make_yolo

ROOT = Path(__file__).resolve().parents[1]
FUZZ_SEED = os.environ.get("DETSERVO_FUZZ_SEED")

FUZZ = settings(
    max_examples=int(os.environ.get("DETSERVO_FUZZ_EXAMPLES", "50")),
    deadline=None,
    derandomize=FUZZ_SEED is None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def fuzz(test):
    test = FUZZ(test)
    return seed(int(FUZZ_SEED))(test) if FUZZ_SEED is not None else test


# what a hostile user types: broken syntax, odd numbers, other types, YAML tricks
TOKENS = [
    "", " ", "\n", "\t", "nan", "NaN", "inf", "-1", "0", "-0.0", "1e309", "3.5", "2.5e-300",
    "9" * 40, "true", "false", "null", "~", "yes", "three", "[", "]", "{", "}", "[a, b]",
    "{a: 1}", ":", "- ", "'", '"', "*a", "&a x", "!!python/object:os.system", "\x00", "é",
    "\ufeff", "..", "/", "../../x", "0x1F", "1_000", "#", "[" * 3000, "{a: " * 200,
]  # fmt: skip

json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.sampled_from(TOKENS),
)
json_any = st.recursive(
    json_leaf,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)


@st.composite
def mutated_text(draw, text: str) -> str:
    """``text`` with 1-3 edits: a token spliced in, a slice deleted, a line doubled or cut."""
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["insert", "replace", "delete", "double", "truncate"]))
        i = draw(st.integers(0, len(text)))
        if op == "insert":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i:]
        elif op == "replace":
            words = text.split(" ")
            k = draw(st.integers(0, len(words) - 1))
            words[k] = draw(st.sampled_from(TOKENS))
            text = " ".join(words)
        elif op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 12)) :]
        elif op == "double":
            lines = text.splitlines(keepends=True) or [""]
            k = draw(st.integers(0, len(lines) - 1))
            text = "".join(lines[: k + 1] + lines[k:])
        else:
            text = text[:i]
    return text


def _paths(value, prefix=()):
    yield prefix
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for k, v in enumerate(value):
            yield from _paths(v, (*prefix, k))


@st.composite
def mutated_document(draw, base):
    """``base`` (a JSON/YAML document) with 1-3 values replaced, deleted or wrapped."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        path = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["replace", "delete", "wrap", "stringify"]))
        if not path:
            doc = draw(json_any) if op == "replace" else ([doc] if op == "wrap" else doc)
            continue
        parent = doc
        for k in path[:-1]:
            parent = parent[k]
        key = path[-1]
        if op == "replace":
            parent[key] = draw(json_any)
        elif op == "delete":
            del parent[key]
        elif op == "wrap":
            parent[key] = [parent[key]]
        else:
            parent[key] = str(parent[key])
    return doc


def draw_mutation(data, text: str, load, dump) -> str:
    """``text`` with edits to its characters, or to its values once parsed by ``load`` and
    written back by ``dump``; hypothesis picks which."""
    if data.draw(st.booleans()):
        return data.draw(mutated_text(text))
    return dump(data.draw(mutated_document(load(text))))


def run_cli(*args) -> int:
    """``detservo ARGS``: the exit code; an exception other than DetservoError escapes."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    errors = [line for line in err.getvalue().splitlines() if line.startswith("error:")]
    assert "Traceback" not in err.getvalue()
    assert code in (0, 1), (code, err.getvalue()[-2000:])  # 2, a usage error, is the test's own
    if code:  # one line per finding (an import lists every bad record), never a stack
        assert errors, err.getvalue()[-2000:]
    return code


def only_detservo_errors(fn) -> None:
    """Run ``fn``; a DetservoError with a one-line message is a fine outcome."""
    try:
        fn()
    except DetservoError as exc:
        message = str(exc).strip()
        assert message and "\n" not in message, repr(message)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """Small valid darknet, YOLO and COCO sources and a canonical dataset, made once."""
    root = tmp_path_factory.mktemp("fuzz-sources")
    darknet = write_toy_darknet(root / "darknet", n=3, seed=5, size=(128, 96), val_fraction=0.34)
    yolo = make_yolo(root / "yolo", ["a", "b"])
    coco = make_coco(root / "coco", n=3)
    assert run_cli("data", "import", darknet, "-f", "darknet", "-o", root / "canon") == 0
    return {"root": root, "darknet": darknet, "yolo": yolo, "coco": coco, "canon": root / "canon"}


@contextlib.contextmanager
def scratch_copy(folder: Path):
    with tempfile.TemporaryDirectory() as tmp:
        dst = Path(tmp) / folder.name
        shutil.copytree(folder, dst)
        yield dst


@fuzz
@given(data=st.data())
def test_darknet_import(sources, data):
    src_root = sources["darknet"].parents[1]
    with scratch_copy(src_root) as root:
        labels = sorted((root / "data" / "obj").glob("*.txt"))
        target = data.draw(
            st.sampled_from([*labels, root / "data" / "obj.names", root / "data" / "obj.data"])
        )
        target.write_text(data.draw(mutated_text(target.read_text())), encoding="utf-8")
        run_cli(
            "data",
            "import",
            root / "data" / "obj.data",
            "-f",
            "darknet",
            "-o",
            root / "out",
        )


@fuzz
@given(data=st.data())
def test_yolo_import(sources, data):
    with scratch_copy(sources["yolo"].parent) as root:
        yaml_path = root / "data.yaml"
        text = draw_mutation(data, yaml_path.read_text(), yaml.safe_load, yaml.safe_dump)
        yaml_path.write_text(text, encoding="utf-8")
        run_cli("data", "import", yaml_path, "-f", "yolo", "-o", root / "out")


@fuzz
@given(data=st.data())
def test_coco_import(sources, data):
    with scratch_copy(sources["coco"].parent) as root:
        path = root / sources["coco"].name
        doc = data.draw(mutated_document(json.loads(path.read_text())))
        path.write_text(json.dumps(doc), encoding="utf-8")
        run_cli(
            "data",
            "import",
            path,
            "-f",
            "coco",
            "--images",
            root / "imgs",
            "-o",
            root / "out",
        )


@fuzz
@given(data=st.data())
def test_validate(sources, data):
    with scratch_copy(sources["canon"]) as root:
        split = data.draw(st.sampled_from(sorted((root / "annotations").glob("*.json"))))
        split.write_text(
            draw_mutation(data, split.read_text(), json.loads, json.dumps), encoding="utf-8"
        )
        run_cli("data", "validate", root)


@fuzz
@given(data=st.data())
def test_predictions_file(sources, data):
    from detservo.datasets.canonical import load
    from detservo.evaluation.predictions import load_predictions

    dataset = load(sources["canon"])
    split = dataset["train"]
    base = [
        {"image_id": img["id"], "category_id": 0, "bbox": [4.0, 4.0, 20.0, 10.0], "score": 0.9}
        for img in split.images
    ]
    text = draw_mutation(data, json.dumps(base), json.loads, json.dumps)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "predictions.json"
        path.write_text(text, encoding="utf-8")
        only_detservo_errors(lambda: load_predictions(path, split, len(dataset.class_names)))


@fuzz
@given(data=st.data())
def test_card(data):
    from detservo.export import card as cards

    base = json.loads((ROOT / "export" / "ssdlite-rcll.json").read_text())
    text = draw_mutation(data, json.dumps(base, indent=1), json.loads, json.dumps)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "model.json"
        path.write_text(text, encoding="utf-8")

        def load():
            card = cards.read_card(path)
            if hasattr(cards, "validate_robot_fields"):
                cards.validate_robot_fields(card, path)

        only_detservo_errors(load)


@fuzz
@given(data=st.data())
def test_recipe(data):
    from detservo.training.recipe import load_recipe

    text = (ROOT / "training" / "fast.yaml").read_text()
    text = draw_mutation(data, text, yaml.safe_load, yaml.safe_dump)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "recipe.yaml"
        path.write_text(text, encoding="utf-8")
        shutil.copy(ROOT / "training" / "augment-synth.yaml", Path(tmp) / "augment-synth.yaml")
        only_detservo_errors(lambda: load_recipe(path))


@fuzz
@given(data=st.data())
def test_robot_file(data):
    from detservo.servo.robot import ROBOTS_DIR, load_robot

    text = (ROBOTS_DIR / "robotino.yaml").read_text()
    text = draw_mutation(data, text, yaml.safe_load, yaml.safe_dump)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "robot.yaml"
        path.write_text(text, encoding="utf-8")
        only_detservo_errors(lambda: load_robot(path))
