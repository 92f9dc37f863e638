name: shelves
description: >
  The paper's "shelves" case (Sec. 6.2.2, Fig. 5, Table 3): a pick-and-place
  between two shelves of an array of shelves with a spatial 9-link arm. From
  the paper: the 9-link arm, an array of shelves, start and goal points inside
  two different shelves. Chosen here (the paper gives no dimensions): the arm
  of robots/spatial9.yaml on a 1.8 m column; a bookcase 0.8 deep in front of
  it (x from 1.6 to 2.4) with boards 0.05 thick at heights 0.7, 1.9 and 3.1,
  side walls at y = +-1.2, a middle divider at y = 0 and a back wall, making
  four compartments 1.2 high and 1.2 wide; the tool starts 0.35 deep inside
  the lower-left compartment and ends inside the upper-right one; metres.
robot:
  dh: ../robots/spatial9.yaml
obstacles:
  - {name: board_low, type: box, size: [0.8, 2.45, 0.05], xyz: [2.0, 0.0, 0.7]}
  - {name: board_mid, type: box, size: [0.8, 2.45, 0.05], xyz: [2.0, 0.0, 1.9]}
  - {name: board_top, type: box, size: [0.8, 2.45, 0.05], xyz: [2.0, 0.0, 3.1]}
  - {name: side_left, type: box, size: [0.8, 0.05, 2.45], xyz: [2.0, -1.2, 1.9]}
  - {name: side_right, type: box, size: [0.8, 0.05, 2.45], xyz: [2.0, 1.2, 1.9]}
  - {name: divider, type: box, size: [0.8, 0.05, 2.45], xyz: [2.0, 0.0, 1.9]}
  - {name: back, type: box, size: [0.05, 2.45, 2.45], xyz: [2.4, 0.0, 1.9]}
task:
  start: {position: [1.95, -0.6, 1.3]}
  goal: {position: [1.95, 0.6, 2.5]}
planner:
  num_control_points: 12
  collision_samples: 32
  clearance: 0.02
  activation_distance: 0.3
