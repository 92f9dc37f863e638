name: carry_upright
description: >
  The Panda carries a tray from one shelf to another with the hand's z axis
  within 10 degrees of straight down (the tray level) along the whole path.
  The tray is a payload fixed to the tool frame: it collides with the shelves
  and the arm's links like a link. A post between the shelves makes the
  straight joint-space line collide. Start and goal are tool positions with
  the hand pointing down; the path constraint certifies the tilt over the
  whole path.
robot:
  example: panda
attached:
  - {name: tray, type: box, size: [0.24, 0.24, 0.01], xyz: [0.0, 0.0, 0.02]}
obstacles:
  - {name: shelf_left, type: box, size: [0.3, 0.3, 0.02], xyz: [0.45, -0.35, 0.25]}
  - {name: shelf_right, type: box, size: [0.3, 0.3, 0.02], xyz: [0.45, 0.35, 0.25]}
  - {name: post, type: cylinder, radius: 0.05, length: 0.9, xyz: [0.5, 0.0, 0.45]}
task:
  start: {position: [0.45, -0.35, 0.42]}
  goal: {position: [0.45, 0.35, 0.42]}
  path_constraints:
    - axis_cone: {axis: z, direction: [0, 0, -1], half_angle: 0.17453292519943295}
