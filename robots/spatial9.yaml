# Spatial 9-link arm for the paper's "shelves" case (Sec. 6.2.2).
# The paper gives no DH table; chosen here: a vertical column (d = 1.8) on a
# base yaw joint, then eight links of 0.6 with alternating perpendicular axes,
# box links 0.15 wide, limits +-pi.
name: spatial9
description: 9-DOF spatial arm on a column (chosen; the paper gives no table)
width: 0.15
joints:
  - {type: revolute, d: 1.8, a: 0.0, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 0.6, alpha: 0.0, lower: -3.14159, upper: 3.14159}
