name: bars
description: >
  The paper's "bars" case (Sec. 6.2.3, Fig. 6): a network of crossing bars
  making a hair-comb like structure, which a 6-DOF arm must reach through.
  From the paper: the 6-DOF spatial arm, the comb of bars, the task
  (1.2, -0.5, 2.5) -> (6, -5, 2.5) from one side of the structure to the
  other. Chosen here (the paper gives no dimensions): the arm of
  robots/spatial6.yaml (shoulder at the task height 2.5); seven vertical
  square bars 0.15 thick and 5.0 tall, 1.2 apart, on a line perpendicular to
  the base-to-goal direction 3.5 from the base, one of them on that
  direction; two crossing horizontal bars at heights 1.0 and 4.0, so the arm
  threads a window 1.05 wide and 2.85 high; metres.
robot:
  dh: ../robots/spatial6.yaml
obstacles:
  - {name: bar_v0, type: box, size: [0.15, 0.15, 5.0], xyz: [0.384, -5.006, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_v1, type: box, size: [0.15, 0.15, 5.0], xyz: [1.152, -4.084, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_v2, type: box, size: [0.15, 0.15, 5.0], xyz: [1.921, -3.163, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_v3, type: box, size: [0.15, 0.15, 5.0], xyz: [2.689, -2.241, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_v4, type: box, size: [0.15, 0.15, 5.0], xyz: [3.457, -1.319, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_v5, type: box, size: [0.15, 0.15, 5.0], xyz: [4.225, -0.397, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_v6, type: box, size: [0.15, 0.15, 5.0], xyz: [4.993, 0.525, 2.5], rpy: [0, 0, 0.8761]}
  - {name: bar_low, type: box, size: [8.4, 0.15, 0.15], xyz: [2.689, -2.241, 1.0], rpy: [0, 0, 0.8761]}
  - {name: bar_high, type: box, size: [8.4, 0.15, 0.15], xyz: [2.689, -2.241, 4.0], rpy: [0, 0, 0.8761]}
task:
  start: {position: [1.2, -0.5, 2.5]}
  goal: {position: [6.0, -5.0, 2.5]}
planner:
  num_control_points: 12
  collision_samples: 32
  clearance: 0.02
  activation_distance: 0.3
