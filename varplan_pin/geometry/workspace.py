"""The mutable Pinocchio and Coal data that the query parts share.

Coal warm-starts each pair's GJK from that pair's previous query on the same
``GeometryData``, so the broad phase, the optimiser's distances and the
certification issue their queries on the same data objects, in the order
their callers make them. Each part reads the data from the
:class:`Workspace` at call time, so replacing one (``workspace.data = ...``)
reaches them all.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from varplan_pin.geometry.collision_model import EPA_TOLERANCE, GJK_TOLERANCE, CollisionModel


class Workspace:
    """Kinematics and geometry data for the queries on one :class:`CollisionModel`.

    Args:
        geometry: The collision model the data are built for.

    Attributes:
        data: Pinocchio data of the robot; the kinematics of the latest
            single-configuration query.
        opt_data: Coal data of the optimiser geometry (signed distances,
            the tolerances of :data:`~varplan_pin.geometry.collision_model.GJK_TOLERANCE`
            and :data:`~varplan_pin.geometry.collision_model.EPA_TOLERANCE`).
        exact_data: Coal data of the exact geometry.
    """

    def __init__(self, geometry: CollisionModel):
        self.geometry = geometry
        self.data = geometry.model.createData()
        # The Coal data are built on first use: the compiled queries have
        # their own, and most plans never touch these (a new one is what a
        # reset gives either way).
        self._exact_data: pin.GeometryData | None = None
        self._opt_data: pin.GeometryData | None = None
        self._views_of: tuple = (None, None)
        self._views: tuple[list, list] = ([], [])

    @property
    def exact_data(self) -> pin.GeometryData:
        """Coal data of the exact geometry."""
        if self._exact_data is None:
            self._exact_data = pin.GeometryData(self.geometry.exact_model)
        return self._exact_data

    @exact_data.setter
    def exact_data(self, value: pin.GeometryData) -> None:
        self._exact_data = value

    @property
    def opt_data(self) -> pin.GeometryData:
        """Coal data of the optimiser geometry (signed distances, Coal's tolerances here)."""
        if self._opt_data is None:
            data = pin.GeometryData(self.geometry.opt_model)
            for req in data.distanceRequests:
                req.enable_signed_distance = True
                req.gjk_tolerance = GJK_TOLERANCE
                req.epa_tolerance = EPA_TOLERANCE
            self._opt_data = data
        return self._opt_data

    @opt_data.setter
    def opt_data(self, value: pin.GeometryData) -> None:
        self._opt_data = value

    def element_views(self) -> tuple[list, list]:
        """References to the elements of ``data.oMi`` and ``opt_data.distanceResults``.

        Indexing a Pinocchio/Coal vector from Python costs about as much as
        reading the element, so the element references are kept; they stay
        valid as the vectors are never resized, and are rebuilt if ``data`` or
        ``opt_data`` is replaced.
        """
        if self._views_of[0] is not self.data or self._views_of[1] is not self.opt_data:
            self._views_of = (self.data, self.opt_data)
            self._views = (self.data.oMi.tolist(), list(self.opt_data.distanceResults))
        return self._views

    def joint_placements(self, qs: np.ndarray) -> np.ndarray:
        """Homogeneous placements of the moving joints at every sample, (S, M, 4, 4).

        Through the kinematics extension when it is built; otherwise one
        forward-kinematics pass per sample into :attr:`data`.

        Args:
            qs: Configurations, shape (S, N) [rad or m per joint].
        """
        geometry = self.geometry
        if geometry.kernel is not None:
            return geometry.kernel.joint_placements(qs, geometry.moving_list)
        model, data, oMi = geometry.model, self.data, self.element_views()[0]
        moving, fk = geometry.moving_list, pin.forwardKinematics
        rows = []
        for q in qs:
            fk(model, data, q)
            rows += [oMi[j].homogeneous for j in moving]
        if not rows:
            return np.empty((len(qs), len(moving), 4, 4))
        return np.concatenate(rows).reshape(len(qs), len(moving), 4, 4)

    def sphere_lower_bounds(self, qs: np.ndarray) -> np.ndarray:
        """Lower bounds on every pair's distance at every configuration, (S, P) [m].

        Distance between bounding spheres (obstacle AABBs), computed for all
        samples at once from the joint placements (obstacles do not move).
        """
        geometry = self.geometry
        return geometry.sphere_bounds(geometry.sphere_centres(self.joint_placements(qs)))

    def sphere_bounds_current(self) -> np.ndarray:
        """Sphere / AABB lower bounds of every pair at the placements in :attr:`data`, (P,) [m]."""
        geometry = self.geometry
        oMi = self.element_views()[0]
        placements = np.array([oMi[j].homogeneous for j in geometry.moving_list]).reshape(-1, 4, 4)
        return geometry.sphere_bounds(geometry.sphere_centres(placements))
