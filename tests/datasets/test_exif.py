"""EXIF orientation: every read of an image gives the displayed image (the one labels are
drawn on), its size included; cv2's own decoding (IMREAD_COLOR applies the tag) is the
independent reference. The EXIF blocks are built here byte by byte (TIFF 6.0 layout)."""

import json
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from detservo.datasets import load
from detservo.datasets.imageio import decode_rgb, read_rgb
from detservo.datasets.validate import validate
from detservo.errors import DetservoError

SHIPPED_SSD = Path(__file__).resolve().parents[2] / "export" / "ssdlite-rcll.onnx"

# The displayed image: 120 wide, 160 tall, grey, a red square at x 10..40, y 100..140.
SHOWN_W, SHOWN_H = 120, 160
SQUARE = (10, 100, 40, 140)  # xyxy, displayed pixels


def tiff_orientation_block(orientation: int, order: str = ">") -> bytes:
    """A TIFF structure whose first IFD holds Make (a dummy) and Orientation (SHORT)."""
    head = (b"MM" if order == ">" else b"II") + struct.pack(order + "HI", 42, 8)
    entries = struct.pack(order + "HHI4s", 0x010F, 2, 4, b"cam\0")  # Make, ASCII, 4 bytes
    entries += struct.pack(order + "HHIHH", 0x0112, 3, 1, orientation, 0)
    return head + struct.pack(order + "H", 2) + entries + struct.pack(order + "I", 0)


def exif_app1(orientation: int, order: str = ">") -> bytes:
    body = b"Exif\0\0" + tiff_orientation_block(orientation, order)
    return b"\xff\xe1" + struct.pack(">H", len(body) + 2) + body


def jpeg_with_orientation(bgr: np.ndarray, orientation: int, order: str = ">") -> bytes:
    """``bgr`` encoded as JPEG, the EXIF APP1 segment placed after the encoder's JFIF APP0."""
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    data = buf.tobytes()
    assert data[2:4] == b"\xff\xe0"
    app0_end = 4 + struct.unpack(">H", data[4:6])[0]
    return data[:app0_end] + exif_app1(orientation, order) + data[app0_end:]


def png_with_orientation(bgr: np.ndarray, orientation: int) -> bytes:
    ok, buf = cv2.imencode(".png", bgr)
    assert ok
    data = buf.tobytes()
    tiff = tiff_orientation_block(orientation)
    chunk = struct.pack(">I", len(tiff)) + b"eXIf" + tiff
    chunk += struct.pack(">I", zlib.crc32(b"eXIf" + tiff))
    return data[:33] + chunk + data[33:]  # after the signature and IHDR (8 + 25 bytes)


def displayed_image() -> np.ndarray:
    """The displayed RGB image (SHOWN_H, SHOWN_W, 3): grey with the red SQUARE."""
    rgb = np.full((SHOWN_H, SHOWN_W, 3), 128, np.uint8)
    x0, y0, x1, y1 = SQUARE
    rgb[y0:y1, x0:x1] = (230, 20, 20)
    return rgb


def rotated_jpeg(path: Path) -> Path:
    """The displayed image stored 160 x 120 with Orientation 6 (display = stored turned
    90 degrees clockwise), as a phone held upright writes it."""
    stored = np.rot90(displayed_image(), k=1)  # counter-clockwise: undoes the display turn
    assert stored.shape == (SHOWN_W, SHOWN_H, 3)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(jpeg_with_orientation(cv2.cvtColor(stored, cv2.COLOR_RGB2BGR), 6))
    return path


def asymmetric_bgr(h: int = 48, w: int = 64) -> np.ndarray:
    """No symmetry of the rectangle maps this image onto itself: three distinct corners."""
    rng = np.random.default_rng(5)
    img = rng.integers(60, 190, (h, w, 3), dtype=np.uint8)
    img[:10, :14] = (0, 0, 255)
    img[-8:, -20:] = (0, 255, 0)
    img[-12:, :6] = (255, 0, 0)
    return img


def assert_square_is_red(rgb: np.ndarray) -> None:
    """The pixels inside SQUARE (2 px in from its edges: JPEG blurs them) are red, and the
    grey band just outside it is not."""
    assert rgb.shape == (SHOWN_H, SHOWN_W, 3)
    x0, y0, x1, y1 = SQUARE
    inside = rgb[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].reshape(-1, 3).astype(int)
    assert inside[:, 0].min() > 190 and inside[:, 1:].max() < 70
    above = rgb[y0 - 8 : y0 - 3, x0:x1].reshape(-1, 3).astype(int)
    assert np.abs(above - 128).max() < 25


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("order", [">", "<"])
def test_jpeg_orientation_matches_cv2(orientation, order):
    data = jpeg_with_orientation(asymmetric_bgr(), orientation, order)
    reference = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    rgb, info = decode_rgb(data, "o.jpg")
    assert np.array_equal(rgb, cv2.cvtColor(reference, cv2.COLOR_BGR2RGB))
    assert (info.width, info.height) == (reference.shape[1], reference.shape[0])
    assert (info.width, info.height) == ((48, 64) if orientation >= 5 else (64, 48))
    assert info.orientation == orientation


@pytest.mark.parametrize("orientation", [3, 6, 8])
def test_png_orientation_matches_cv2(orientation):
    data = png_with_orientation(asymmetric_bgr(), orientation)
    reference = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    rgb, info = decode_rgb(data, "o.png")
    assert np.array_equal(rgb, cv2.cvtColor(reference, cv2.COLOR_BGR2RGB))
    assert info.orientation == orientation


def webp_with_orientation(bgr: np.ndarray, orientation: int) -> bytes:
    """A lossless WebP in the extended (VP8X) layout with an EXIF chunk after the image."""
    ok, buf = cv2.imencode(".webp", bgr, [cv2.IMWRITE_WEBP_QUALITY, 101])
    assert ok
    image_chunk = buf.tobytes()[12:]
    h, w = bgr.shape[:2]
    vp8x = b"VP8X" + struct.pack("<I", 10) + bytes([0x08, 0, 0, 0])  # flags: EXIF present
    vp8x += (w - 1).to_bytes(3, "little") + (h - 1).to_bytes(3, "little")
    tiff = tiff_orientation_block(orientation)
    exif = b"EXIF" + struct.pack("<I", len(tiff)) + tiff + b"\0" * (len(tiff) & 1)
    body = b"WEBP" + vp8x + image_chunk + exif
    return b"RIFF" + struct.pack("<I", len(body)) + body


def test_webp_orientation_matches_cv2():
    data = webp_with_orientation(asymmetric_bgr(), 8)
    reference = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert reference.shape[:2] == (64, 48)
    rgb, info = decode_rgb(data, "o.webp")
    assert np.array_equal(rgb, cv2.cvtColor(reference, cv2.COLOR_BGR2RGB))
    assert info.orientation == 8


@pytest.mark.parametrize("orientation", [0, 9, 65535])
def test_orientation_outside_1_to_8_reads_as_stored(orientation):
    bgr = asymmetric_bgr()
    rgb, info = decode_rgb(jpeg_with_orientation(bgr, orientation), "o.jpg")
    plain = cv2.imdecode(cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 95])[1], 1)
    assert info.orientation == 1 and np.array_equal(rgb, cv2.cvtColor(plain, cv2.COLOR_BGR2RGB))


def test_rotated_jpeg_reads_as_displayed(tmp_path):
    path = rotated_jpeg(tmp_path / "shot.jpg")
    stored = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert stored.shape[:2] == (SHOWN_W, SHOWN_H)  # the file is 160 x 120
    assert_square_is_red(read_rgb(path))


def write_darknet(root: Path) -> Path:
    (root / "data" / "obj").mkdir(parents=True)
    rotated_jpeg(root / "data" / "obj" / "shot.jpg")
    x0, y0, x1, y1 = SQUARE
    cx, cy = (x0 + x1) / 2 / SHOWN_W, (y0 + y1) / 2 / SHOWN_H
    w, h = (x1 - x0) / SHOWN_W, (y1 - y0) / SHOWN_H
    (root / "data" / "obj" / "shot.txt").write_text(f"0 {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}\n")
    (root / "data" / "obj.names").write_text("square\n")
    (root / "data" / "train.txt").write_text("data/obj/shot.jpg\n")
    (root / "data" / "obj.data").write_text(
        "classes = 1\ntrain = data/train.txt\nnames = data/obj.names\n"
    )
    return root / "data" / "obj.data"


def write_yolo(root: Path) -> Path:
    rotated_jpeg(root / "images" / "train" / "shot.jpg")
    x0, y0, x1, y1 = SQUARE
    cx, cy = (x0 + x1) / 2 / SHOWN_W, (y0 + y1) / 2 / SHOWN_H
    w, h = (x1 - x0) / SHOWN_W, (y1 - y0) / SHOWN_H
    (root / "labels" / "train").mkdir(parents=True)
    (root / "labels" / "train" / "shot.txt").write_text(f"0 {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}\n")
    (root / "data.yaml").write_text("path: .\ntrain: images/train\nnames: [square]\n")
    return root / "data.yaml"


def write_coco(root: Path, record_size=(SHOWN_W, SHOWN_H)) -> Path:
    rotated_jpeg(root / "imgs" / "shot.jpg")
    x0, y0, x1, y1 = SQUARE
    coco = {
        "images": [
            {"id": 1, "file_name": "shot.jpg", "width": record_size[0], "height": record_size[1]}
        ],
        "annotations": [
            {
                "id": 1,
                "image_id": 1,
                "category_id": 1,
                "bbox": [x0, y0, x1 - x0, y1 - y0],
                "area": (x1 - x0) * (y1 - y0),
                "iscrowd": 0,
            }
        ],
        "categories": [{"id": 1, "name": "square"}],
    }
    (root / "instances_train.json").write_text(json.dumps(coco))
    return root / "instances_train.json"


def import_args(fmt: str, root: Path) -> list:
    if fmt == "darknet":
        return [write_darknet(root), "-f", "darknet"]
    if fmt == "yolo":
        return [write_yolo(root), "-f", "yolo"]
    return [write_coco(root), "-f", "coco", "--images", root / "imgs"]


@pytest.mark.parametrize("fmt", ["darknet", "yolo", "coco"])
def test_import_records_the_displayed_size_and_the_box_on_the_square(tmp_path, cli, fmt):
    r = cli("data", "import", *import_args(fmt, tmp_path / "src"), "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    split = load(tmp_path / "ds")["train"]
    rec = split.images[0]
    assert (rec["width"], rec["height"]) == (SHOWN_W, SHOWN_H)
    boxes, _ = split.targets(0)
    assert np.allclose(boxes, [SQUARE], atol=1e-3)
    sample = split.sample(0)  # what training, eval, augment and preview read
    assert_square_is_red(sample.image)
    x0, y0, x1, y1 = np.round(sample.boxes[0]).astype(int)
    assert sample.image[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2, 0].min() > 190
    assert not validate(tmp_path / "ds").errors
    stored = split.image_path(0).read_bytes()  # the source's bytes, EXIF tag included
    assert stored == next((tmp_path / "src").rglob("shot.jpg")).read_bytes()


def test_validate_names_the_orientation_of_a_record_with_the_stored_size(tmp_path, cli):
    src = write_darknet(tmp_path / "src")
    assert cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds").code == 0
    ann = tmp_path / "ds" / "annotations" / "train.json"
    coco = json.loads(ann.read_text())
    coco["images"][0].update(width=SHOWN_H, height=SHOWN_W)  # as a header-only reader saw it
    ann.write_text(json.dumps(coco))
    (finding,) = [f for f in validate(tmp_path / "ds").errors if f.kind == "size-mismatch"]
    assert finding.message == (
        f"record says {SHOWN_H} x {SHOWN_W} but the image is {SHOWN_W} x {SHOWN_H} as "
        f"displayed (stored {SHOWN_H} x {SHOWN_W}, EXIF orientation 6)"
    )


@pytest.mark.parametrize("fmt", ["darknet", "yolo", "coco"])
def test_export_then_import_keeps_the_displayed_size_and_box(tmp_path, cli, fmt):
    """Export copies the file (tag included) and writes the labels on the displayed image,
    as labelling tools read it: imported again, the same record and box."""
    src = write_darknet(tmp_path / "src")
    assert cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds").code == 0
    r = cli("data", "export", tmp_path / "ds", "--format", fmt, "--out", tmp_path / "out")
    assert r.code == 0, r.err
    exported = {"darknet": "obj.data", "yolo": "data.yaml", "coco": "*.json"}[fmt]
    (again,) = sorted((tmp_path / "out").rglob(exported))
    extra = ["--images", tmp_path / "out" / "images"] if fmt == "coco" else []
    r = cli("data", "import", again, "-f", fmt, *extra, "-o", tmp_path / "ds2")
    assert r.code == 0, r.err
    split = load(tmp_path / "ds2")["train"]
    assert (split.images[0]["width"], split.images[0]["height"]) == (SHOWN_W, SHOWN_H)
    assert np.allclose(split.targets(0)[0], [SQUARE], atol=1e-3)
    assert_square_is_red(split.read_image(0))


def test_coco_record_with_the_stored_size_is_a_size_mismatch(tmp_path, cli):
    src = write_coco(tmp_path / "src", record_size=(SHOWN_H, SHOWN_W))
    images = tmp_path / "src" / "imgs"
    r = cli("data", "import", src, "-f", "coco", "--images", images, "-o", tmp_path / "ds")
    assert r.code == 1
    assert f"record says {SHOWN_H} x {SHOWN_W} but the image is {SHOWN_W} x {SHOWN_H}" in r.err


def test_training_tensor_and_target_agree_on_the_rotated_image(tmp_path, cli):
    pytest.importorskip("torch")
    from detservo.training.data import DetectionDataset

    src = write_darknet(tmp_path / "src")
    assert cli("data", "import", src, "-f", "darknet", "-o", tmp_path / "ds").code == 0
    image, target, _ = DetectionDataset(load(tmp_path / "ds")["train"])[0]
    assert tuple(image.shape) == (3, SHOWN_H, SHOWN_W)
    x0, y0, x1, y1 = (round(float(v)) for v in target["boxes"][0])
    assert (x0, y0, x1, y1) == SQUARE
    assert float(image[0, y0 + 2 : y1 - 2, x0 + 2 : x1 - 2].min()) > 190 / 255


def test_predict_reads_the_displayed_image(tmp_path):
    pytest.importorskip("onnxruntime")
    from detservo.export.predict import predict_sources

    shot = rotated_jpeg(tmp_path / "shots" / "shot.jpg")
    out = tmp_path / "pred"
    # a threshold no score passes: the drawn frame is the frame predict read, undrawn
    predict_sources(SHIPPED_SSD, [shot], out, score_threshold=1.0)
    (record,) = json.loads((out / "detections.json").read_text())
    assert (record["width"], record["height"]) == (SHOWN_W, SHOWN_H)
    drawn = cv2.cvtColor(cv2.imread(str(out / record["image"])), cv2.COLOR_BGR2RGB)
    reference = cv2.cvtColor(cv2.imread(str(shot), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert drawn.shape == reference.shape
    assert np.abs(drawn.astype(int) - reference.astype(int)).mean() < 3  # JPEG re-encoding
    assert_square_is_red(drawn)


def test_portrait_frames_without_orientation_import_as_stored(tmp_path, cli):
    root = tmp_path / "y"
    (root / "images" / "train").mkdir(parents=True)
    (root / "labels" / "train").mkdir(parents=True)
    img = np.full((800, 608, 3), 90, np.uint8)
    img[600:700, 50:150] = (0, 0, 255)  # red (BGR), x 50..150, y 600..700
    cv2.imwrite(str(root / "images" / "train" / "p.jpg"), img)
    cx, cy, w, h = 100 / 608, 650 / 800, 100 / 608, 100 / 800
    (root / "labels" / "train" / "p.txt").write_text(f"0 {cx:.6f} {cy:.6f} {w:.6f} {h:.6f}\n")
    (root / "data.yaml").write_text("path: .\ntrain: images/train\nnames: [square]\n")
    r = cli("data", "import", root / "data.yaml", "-f", "yolo", "-o", tmp_path / "ds")
    assert r.code == 0, r.err
    split = load(tmp_path / "ds")["train"]
    assert (split.images[0]["width"], split.images[0]["height"]) == (608, 800)
    sample = split.sample(0)
    assert sample.image.shape == (800, 608, 3)
    x0, y0, x1, y1 = np.round(sample.boxes[0]).astype(int)
    assert (x0, y0, x1, y1) == (50, 600, 150, 700)
    assert sample.image[y0 + 2 : y1 - 2, x0 + 2 : x1 - 2, 0].min() > 190


def test_an_image_whose_record_holds_another_size_is_refused_when_read(canonical, cli):
    """A record of an image's stored size, where its orientation turns it (a dataset
    imported before orientation was applied), would put every box on the wrong pixels:
    reading the sample refuses it in one line, as `data validate` reports it."""
    path = canonical / "annotations" / "train.json"
    coco = json.loads(path.read_text())
    record = coco["images"][0]
    record["width"], record["height"] = record["height"], record["width"]
    path.write_text(json.dumps(coco))
    split = load(canonical)["train"]
    with pytest.raises(DetservoError, match="as displayed, its record says"):
        split.sample(0)
    r = cli(
        "data",
        "preview",
        canonical,
        "--split",
        "train",
        "--n",
        12,
        "--out",
        canonical.parent / "p.png",
    )
    assert r.code == 1 and len(r.err.strip().splitlines()) == 1
    assert "its record says" in r.err
