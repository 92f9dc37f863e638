// Batched Coal distance queries for CollisionWorld.distances.
//
// The Python loop around Coal (one computeDistances per sample, then one
// attribute read per pair result) cost about twice the queries themselves;
// this module runs the same per-pair queries (one coal::ComputeDistance per
// pair, which keeps its GJK warm start like Pinocchio's) over every
// (sample, pair) of a batch in one call and returns flat arrays.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <coal/collision_data.h>
#include <coal/config.hh>
#include <coal/distance.h>
#include <coal/shape/convex.h>
#include <coal/shape/geometric_shapes.h>

#include <memory>
#include <stdexcept>
#include <vector>

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IndexArray = py::array_t<long long, py::array::c_style | py::array::forcecast>;

class BatchDistance {
 public:
  BatchDistance(double gjk_tolerance, double epa_tolerance) {
    request_.enable_signed_distance = true;
    request_.gjk_tolerance = gjk_tolerance;
    request_.epa_tolerance = epa_tolerance;
    // Each pair's query starts from its last separating direction, as
    // Pinocchio's GeometryData sets it (hence one request per pair).
    request_.gjk_initial_guess = coal::GJKInitialGuess::CachedGuess;
  }

  int add_box(double hx, double hy, double hz) {
    return add(std::make_shared<coal::Box>(2.0 * hx, 2.0 * hy, 2.0 * hz));
  }
  int add_sphere(double r) { return add(std::make_shared<coal::Sphere>(r)); }
  int add_cylinder(double r, double half_length) {
    return add(std::make_shared<coal::Cylinder>(r, 2.0 * half_length));
  }
  int add_capsule(double r, double half_length) {
    return add(std::make_shared<coal::Capsule>(r, 2.0 * half_length));
  }
  // Convex hull of points (V, 3), built by qhull as Python's buildConvexHull does.
  int add_convex_hull(Array points) {
    auto p = points.unchecked<2>();
    if (p.shape(1) != 3) throw std::invalid_argument("points must have shape (V, 3)");
    auto vertices = std::make_shared<std::vector<coal::Vec3s>>();
    for (py::ssize_t i = 0; i < p.shape(0); ++i)
      vertices->emplace_back(p(i, 0), p(i, 1), p(i, 2));
    std::shared_ptr<coal::CollisionGeometry> hull(coal::ConvexBase::convexHull(
        vertices, static_cast<unsigned int>(vertices->size()), true, "Qt"));
    return add(hull);
  }

  // Shape `index` of `other`, shared (not copied): robots reuse their hulls
  // across scenes instead of running qhull again.
  int add_shape_of(const BatchDistance& other, int index) {
    if (index < 0 || index >= (int)other.shapes_.size())
      throw std::out_of_range("shape index out of range");
    shapes_.push_back(other.shapes_[index]);
    return (int)shapes_.size() - 1;
  }

  // Declares pair k = (a, b) of shape indices; pairs are numbered in order.
  void add_pair(int a, int b) {
    if (a < 0 || b < 0 || a >= (int)shapes_.size() || b >= (int)shapes_.size())
      throw std::out_of_range("shape index out of range");
    functors_.emplace_back(shapes_[a].get(), shapes_[b].get());
    requests_.push_back(request_);
    pairs_.emplace_back(a, b);
  }

  // Distances of pairs `pair[i]` at samples `sample[i]`, with the shapes placed
  // by `placements` (S, G, 4, 4) homogeneous matrices. Returns
  // (distance (K,), normal (K, 3), nearest point on the first shape (K, 3)).
  py::tuple distances(Array placements, IndexArray sample, IndexArray pair) {
    auto P = placements.unchecked<4>();
    auto s = sample.unchecked<1>();
    auto k = pair.unchecked<1>();
    const py::ssize_t n = s.shape(0);
    if (k.shape(0) != n) throw std::invalid_argument("sample and pair lengths differ");
    if (P.shape(2) != 4 || P.shape(3) != 4)
      throw std::invalid_argument("placements must have shape (S, G, 4, 4)");
    for (py::ssize_t i = 0; i < n; ++i) {
      if (s(i) < 0 || s(i) >= P.shape(0) || k(i) < 0 || k(i) >= (long long)pairs_.size())
        throw std::out_of_range("sample or pair index out of range");
      auto [a, b] = pairs_[k(i)];
      if (a >= P.shape(1) || b >= P.shape(1)) throw std::out_of_range("no placement for a shape");
    }
    Array dist(n), normal({n, (py::ssize_t)3}), point({n, (py::ssize_t)3});
    auto d = dist.mutable_unchecked<1>();
    auto nn = normal.mutable_unchecked<2>();
    auto pp = point.mutable_unchecked<2>();
    {
      py::gil_scoped_release release;
      coal::DistanceResult result;
      for (py::ssize_t i = 0; i < n; ++i) {
        auto [a, b] = pairs_[k(i)];
        const coal::Transform3s ta = transform(P, s(i), a), tb = transform(P, s(i), b);
        result.clear();
        d(i) = functors_[k(i)](ta, tb, requests_[k(i)], result);
        for (int c = 0; c < 3; ++c) {
          nn(i, c) = result.normal[c];
          pp(i, c) = result.nearest_points[0][c];
        }
      }
    }
    return py::make_tuple(dist, normal, point);
  }

  int num_shapes() const { return (int)shapes_.size(); }
  int num_pairs() const { return (int)pairs_.size(); }

 private:
  int add(std::shared_ptr<coal::CollisionGeometry> shape) {
    shape->computeLocalAABB();
    shapes_.push_back(std::move(shape));
    return (int)shapes_.size() - 1;
  }

  template <typename View>
  static coal::Transform3s transform(const View& P, py::ssize_t s, int g) {
    coal::Matrix3s R;
    coal::Vec3s t;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) R(r, c) = P(s, g, r, c);
      t[r] = P(s, g, r, 3);
    }
    return coal::Transform3s(R, t);
  }

  coal::DistanceRequest request_;  // the template of every pair's request
  std::vector<coal::DistanceRequest> requests_;
  std::vector<std::shared_ptr<coal::CollisionGeometry>> shapes_;
  std::vector<coal::ComputeDistance> functors_;
  std::vector<std::pair<int, int>> pairs_;
};

PYBIND11_MODULE(_coal_batch, m) {
  m.doc() = "Batched Coal distance queries (see varplan_pin.collision).";
  // The Coal headers this was compiled against; the loader refuses the module
  // when the installed Coal differs (its classes' layout could).
  m.attr("COAL_VERSION") = COAL_VERSION;
  py::class_<BatchDistance>(m, "BatchDistance")
      .def(py::init<double, double>(), py::arg("gjk_tolerance"), py::arg("epa_tolerance"))
      .def("add_box", &BatchDistance::add_box)
      .def("add_sphere", &BatchDistance::add_sphere)
      .def("add_cylinder", &BatchDistance::add_cylinder)
      .def("add_capsule", &BatchDistance::add_capsule)
      .def("add_convex_hull", &BatchDistance::add_convex_hull)
      .def("add_shape_of", &BatchDistance::add_shape_of)
      .def("add_pair", &BatchDistance::add_pair)
      .def("distances", &BatchDistance::distances)
      .def_property_readonly("num_shapes", &BatchDistance::num_shapes)
      .def_property_readonly("num_pairs", &BatchDistance::num_pairs);
}
