# The paper's evaluation layout (Tschesche et al., Section 4.2 and Figure 4; the poses
# are those of the team's evaluation skill, fawkes-robotino evaluate_vs.lua): three
# machines of team cyan on the main track (14 m x 8 m).
# Poses in the map frame: x, y in metres, yaw in radians.
name: paper-evaluation
description: "Machines of the paper's 100-task benchmark (7 picks, 3 puts from 10 start poses)"
team: cyan
field: {x: [-7.0, 7.0], y: [0.0, 8.0], wall_height: 0.5}
machines:
  - {name: C-BS, type: BS, x: -1.5, y: 1.475, yaw: 0.0}
  - {name: C-CS1, type: CS, x: -2.518, y: 3.518, yaw: -2.356}
  - {name: C-RS1, type: RS, x: -4.525, y: 2.5, yaw: -1.5708}
