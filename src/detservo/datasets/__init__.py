"""The dataset stage: the canonical dataset, import/export, validation, split, stats, preview.

Entry points: :func:`load` opens a canonical dataset; :class:`DatasetWriter`
writes one atomically; :class:`DatasetSpec` is ``dataset.yaml``.
"""

from detservo.datasets.canonical import Dataset, DatasetWriter, Sample, Split, load
from detservo.datasets.spec import ClassSpec, DatasetSpec

__all__ = ["ClassSpec", "Dataset", "DatasetSpec", "DatasetWriter", "Sample", "Split", "load"]
