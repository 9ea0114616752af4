"""detservo: from labelled images to a robot that grasps.

Stages (each a subpackage, data flows one way):
datasets -> augment -> training -> export -> servo, with evaluation beside them
and geometry/scene as the robot-side maths and synthetic world.
"""

__version__ = "0.1.0"

import os as _os

# OpenMP threads that spin while waiting for work starve the DataLoader workers and any
# other process on a small CPU, so they wait passively. Takes effect only when detservo
# is imported before torch; an explicit setting wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
