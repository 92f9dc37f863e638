"""Collision geometry, distances and path verification.

:class:`~varplan_pin.geometry.world.CollisionWorld` (``world``) is the entry
point; it composes the collision model (``collision_model``), the shared
Pinocchio and Coal data (``workspace``), the boolean checks
(``broad_phase``), the optimiser's distances (``distances``, batched in C++
by ``batch_distance`` when built) and the certified bounds
(``certification``). ``obstacles`` builds the obstacle shapes,
``infringement`` the paper's proximity measure, ``verification`` the path
measures and the exact-geometry check.
"""
