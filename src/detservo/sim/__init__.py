"""detservo.sim: the simulated robot that the servo is checked against (numpy, OpenCV,
onnxruntime; no torch).

- :mod:`.simulation`: one attempt: the kinematic robot, its rendered eye-in-hand camera,
  the detector in the loop, :class:`~detservo.servo.api.VisualServo` driving it.
- :mod:`.drive`, :mod:`.navigation`: the omni base with slip and odometry drift, and the
  navigation stack's stand-in.
- :mod:`.oracle`: the ground-truth detector with noise, misses and false positives.
- :mod:`.openloop`: the open-loop (ICP-style) baseline.
- :mod:`.attempt`, :mod:`.bench`: what ``detservo sim`` and ``detservo bench`` run;
  :mod:`.plots`: their pictures and the camera video.
"""
