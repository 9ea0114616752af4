"""detservo: from labelled images to a robot that grasps.

Stages (each a subpackage, data flows one way):
datasets -> augment -> training -> export -> servo, with evaluation beside them
and geometry/scene as the robot-side maths and synthetic world.
"""

__version__ = "0.1.0"
