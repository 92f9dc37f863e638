name: staggered_cubes
description: >
  The paper's "staggered obstacles" case (Sec. 6.2.1, Fig. 4, Table 2). From the
  paper: a spatial 8-DOF arm, ten cubical boxes placed at random, the task
  (4, -4, 3) -> (5, 0, -5). Chosen here (the paper gives neither the DH table
  nor the cube positions): the arm of robots/spatial8.yaml (links of 1.5 with
  alternating perpendicular axes, 0.3 wide); ten unit cubes drawn once with
  numpy's default_rng(2013) around the segment between the start and goal
  points (kept 1.5 away from both points and 2.0 from the base, 1.6 apart),
  their coordinates frozen below; units read as metres.
robot:
  dh: ../robots/spatial8.yaml
obstacles:
  - {name: cube0, type: box, size: [1.0, 1.0, 1.0], xyz: [4.41, -2.14, -0.76]}
  - {name: cube1, type: box, size: [1.0, 1.0, 1.0], xyz: [2.6, -0.22, -0.27]}
  - {name: cube2, type: box, size: [1.0, 1.0, 1.0], xyz: [1.19, -2.19, 0.03]}
  - {name: cube3, type: box, size: [1.0, 1.0, 1.0], xyz: [2.54, -2.54, 2.26]}
  - {name: cube4, type: box, size: [1.0, 1.0, 1.0], xyz: [3.04, 0.58, -3.06]}
  - {name: cube5, type: box, size: [1.0, 1.0, 1.0], xyz: [2.59, -1.24, 1.0]}
  - {name: cube6, type: box, size: [1.0, 1.0, 1.0], xyz: [6.01, -0.83, -2.96]}
  - {name: cube7, type: box, size: [1.0, 1.0, 1.0], xyz: [3.55, -5.23, -3.65]}
  - {name: cube8, type: box, size: [1.0, 1.0, 1.0], xyz: [5.3, 1.96, -4.24]}
  - {name: cube9, type: box, size: [1.0, 1.0, 1.0], xyz: [2.41, -0.81, -1.97]}
task:
  start: {position: [4.0, -4.0, 3.0]}
  goal: {position: [5.0, 0.0, -5.0]}
planner:
  num_control_points: 12
  collision_samples: 32
  clearance: 0.05
  activation_distance: 1.0
