# Planar 8-link arm of the paper's 2-D case (Sec. 6.1).
# From the paper: link lengths [8, 8, 7, 7, 6, 6, 6, 6], base at (0, 0, 0).
# Chosen here: box links 1.0 wide, joint limits +-pi (the paper gives neither).
name: planar8
description: Shukla et al. 2013, Sec. 6.1 planar 8-DOF manipulator
width: 1.0
joints:
  - {type: revolute, a: 8.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 8.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 7.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 7.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 6.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 6.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 6.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 6.0, lower: -3.14159, upper: 3.14159}
