name: planar_three_obstacles
description: >
  The paper's 2-D case (Sec. 6.1, Fig. 3, Table 1). From the paper: the planar
  8-link arm with link lengths [8, 8, 7, 7, 6, 6, 6, 6] and base at (0, 0, 0),
  three obstacles, and the task (40, 30, 0) -> (30, 10, 0). Chosen here (the
  paper gives no coordinates): three round obstacles (cylinders along z, as
  thick as the plane of motion is wide), one between the start and goal
  points that the end effector must pass around, one above and one below the
  arm's sweep; link width 1.0; units read as metres.
robot:
  dh: ../robots/planar8.yaml
obstacles:
  - {name: between, type: cylinder, radius: 3.0, length: 40.0, xyz: [37.0, 19.0, 0.0]}
  - {name: above, type: cylinder, radius: 4.0, length: 40.0, xyz: [18.0, 30.0, 0.0]}
  - {name: below, type: cylinder, radius: 3.5, length: 40.0, xyz: [22.0, 2.0, 0.0]}
task:
  start: {position: [40.0, 30.0, 0.0]}
  goal: {position: [30.0, 10.0, 0.0]}
planner:
  num_control_points: 12
  clearance: 0.2
  activation_distance: 3.0
