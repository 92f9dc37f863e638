# Spatial 6-DOF arm for the paper's "bars" case (Sec. 6.2.3).
# The paper gives no DH table; chosen here: a shoulder at the task height
# (d = 2.5) on a base yaw joint, two long links of 2.5 in a vertical plane, a
# three-link wrist of 1.5, 1.0 and 1.0, box links 0.25 wide, limits +-pi.
name: spatial6
description: 6-DOF spatial arm (chosen; the paper gives no table)
width: 0.25
joints:
  - {type: revolute, d: 2.5, a: 0.0, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 2.5, alpha: 0.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 2.5, alpha: 0.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.0, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.0, alpha: 0.0, lower: -3.14159, upper: 3.14159}
