# Spatial 8-DOF arm for the paper's "staggered obstacles" case (Sec. 6.2.1).
# The paper gives no DH table; chosen here: eight revolute joints with equal
# links of 1.5 and alternating perpendicular axes (alpha = +-pi/2), a base
# joint about the vertical axis, box links 0.3 wide, limits +-pi.
name: spatial8
description: Hyper-redundant 8-DOF spatial arm (chosen; the paper gives no table)
width: 0.3
joints:
  - {type: revolute, a: 1.5, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: 0.0, lower: -3.14159, upper: 3.14159}
