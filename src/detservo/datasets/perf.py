"""Dataset-stage benchmarks: import and validate throughput on a 1000-image darknet dataset."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from detservo.datasets.importer import import_dataset
from detservo.datasets.toy import write_toy_darknet
from detservo.datasets.validate import validate
from detservo.perf import PerfRow, median_time


def run(quick: bool = False) -> list[PerfRow]:
    n = 200 if quick else 1000
    repeats = 1 if quick else 3
    workers = os.cpu_count() or 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="detservo-bench-") as tmp:
        tmp = Path(tmp)
        obj = write_toy_darknet(tmp / "src", n=n, seed=0)
        out = tmp / "canonical"

        def do_import():
            if out.exists():
                shutil.rmtree(out)
            import_dataset(obj, "darknet", out, workers=workers)

        t = median_time(do_import, repeats=repeats, warmup=0)
        detail = f"{n} JPEG 640x480, decode + hash + box checks + copy; median of {repeats}"
        rows.append(
            PerfRow("datasets", "data import (darknet)", n / t, "images/s", workers, detail)
        )
        t = median_time(lambda: validate(out, workers=workers), repeats=repeats, warmup=0)
        detail = f"{n} JPEG 640x480, full decode + hash + record checks; median of {repeats}"
        rows.append(PerfRow("datasets", "data validate", n / t, "images/s", workers, detail))
    return rows
