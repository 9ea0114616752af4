# The RoboCup 2022 Grasping Challenge layout (Tschesche et al., Section 4.2): three
# machines on the 5 m x 5 m challenge track; a base is carried from each
# machine's output to its input, three times per machine.
# Poses in the map frame: x, y in metres, yaw in radians.
name: grasping-challenge
description: "Grasping Challenge: output -> input of the same machine, 3 times per machine"
team: cyan
field: {x: [-5.0, 0.0], y: [0.0, 5.0], wall_height: 0.5}
machines:
  - {name: C-BS, type: BS, x: -0.475, y: 1.5, yaw: 1.5708}
  - {name: C-CS1, type: CS, x: -4.475, y: 2.5, yaw: 1.5708}
  - {name: C-RS1, type: RS, x: -1.5, y: 4.525, yaw: 3.14159}
