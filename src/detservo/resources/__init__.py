"""Files that ship inside the package, so that any install finds them from any directory.

``robots/``: robot configs (``robotino.yaml``, the reference robot; ``icp-baseline.yaml``,
the open-loop baseline's parameters); ``worlds/``: machine layouts of the RCLL field;
``benchmarks/``: the protocols of ``detservo bench``; ``datasets/``: the RCLL dataset spec
(``rcll.yaml``: class names and physical sizes) and the default config of
``detservo data synth`` (``rcll-synth.yaml``), the randomized world's config and spec
(``randomized-synth.yaml``, ``randomized.yaml``: the RCLL classes plus generic shapes); ``training/``: the default recipe of
``detservo train`` (``fast.yaml``, with the ``augment-synth.yaml`` it names), the same
files as the repository's ``training/`` holds; ``profiles/``: the fault profiles of
``detservo bench`` and ``detservo sim`` (``ideal``, ``realistic``). A user's own file is passed by path
wherever a shipped name is accepted.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def shipped(kind: str) -> Path:
    """The folder of the shipped ``kind`` files (``robots``, ``worlds``, ``benchmarks``, ``datasets``,
    ``training``, ``profiles``)."""
    return Path(str(files(__name__) / kind))
