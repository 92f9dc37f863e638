# Spatial 6-DOF arm for the paper's "bars" case (Sec. 6.2.3).
# The paper gives no DH table; chosen here: a shoulder at the task height
# (d = 2.5) on a base yaw joint, three links of 2.0 (the first two in a
# vertical plane), a wrist of 1.5 and 1.0 with perpendicular axes, box links
# 0.25 wide, limits +-pi; reach 8.5 from the shoulder.
name: spatial6
description: 6-DOF spatial arm (chosen; the paper gives no table)
width: 0.25
joints:
  - {type: revolute, d: 2.5, a: 0.0, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 2.0, alpha: 0.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 2.0, alpha: 0.0, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 2.0, alpha: 1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.5, alpha: -1.5708, lower: -3.14159, upper: 3.14159}
  - {type: revolute, a: 1.0, alpha: 0.0, lower: -3.14159, upper: 3.14159}
