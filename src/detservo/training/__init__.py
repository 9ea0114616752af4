"""The training stage: torchvision detectors by name, the fine-tuning loop, checkpoints.

:mod:`.registry` builds a model and fits its class head; :mod:`.recipe` is the strict
``training/*.yaml`` schema; :mod:`.loop` is ``detservo train`` (one process or many under
torchrun, :mod:`.distributed`); :mod:`.init_weights` gives a new run its weights;
:mod:`.resume` holds the rules of the run folder and ``--resume``; :mod:`.checkpoint`
writes and reads plain-data checkpoints. Needs the ``train`` extra (torch, torchvision).
"""
