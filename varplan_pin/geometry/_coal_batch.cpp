// Batched Coal distance queries for CollisionWorld (see batch_distance.py).
//
// The Python loop around Coal (one computeDistances per sample, then one
// attribute read per pair result) costs more than the queries themselves.
// This module runs the same per-pair queries (one coal::ComputeDistance per
// pair, with its own request, so each keeps its GJK warm start as in
// Pinocchio's GeometryData) over a whole batch in one call:
// - `evaluate`: the optimiser's call, culling by given lower bounds, then
//   by bounding spheres and oriented bounding boxes, queries and the scatter
//   of the results;
// - `clearance`: certified bounds, each pair as far as it needs (the verifier);
// - `distances`: given (sample, pair) combinations only.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <coal/BVH/BVH_model.h>
#include <coal/collision.h>
#include <coal/collision_data.h>
#include <coal/config.hh>
#include <coal/distance.h>
#include <coal/shape/convex.h>
#include <coal/shape/geometric_shapes.h>

#include <algorithm>
#include <cmath>
#include <limits>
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
    const int added = add(other.shapes_[index]);
    exact_[added] = other.exact_[index];
    return added;
  }

  // The exact geometry of shape `index` when it is a triangle mesh whose
  // convex hull the shape is: vertices (V, 3) and triangles (T, 3), in the
  // shape's frame. `first_collision(..., exact=true)` confirms the hulls'
  // collisions on it.
  void set_exact_mesh(int index, Array vertices, IndexArray triangles) {
    if (index < 0 || index >= (int)shapes_.size()) throw std::out_of_range("shape index out of range");
    auto v = vertices.unchecked<2>();
    auto t = triangles.unchecked<2>();
    if (v.shape(1) != 3 || t.shape(1) != 3)
      throw std::invalid_argument("vertices and triangles must have shape (V, 3) and (T, 3)");
    std::vector<coal::Vec3s> points;
    for (py::ssize_t i = 0; i < v.shape(0); ++i) points.emplace_back(v(i, 0), v(i, 1), v(i, 2));
    std::vector<coal::Triangle> faces;
    for (py::ssize_t i = 0; i < t.shape(0); ++i) {
      for (int c = 0; c < 3; ++c)
        if (t(i, c) < 0 || t(i, c) >= v.shape(0)) throw std::out_of_range("triangle index out of range");
      faces.emplace_back((coal::Triangle::index_type)t(i, 0), (coal::Triangle::index_type)t(i, 1),
                         (coal::Triangle::index_type)t(i, 2));
    }
    auto mesh = std::make_shared<coal::BVHModel<coal::OBBRSS>>();
    mesh->beginModel();
    mesh->addSubModel(points, faces);
    mesh->endModel();
    mesh->computeLocalAABB();
    exact_[index] = mesh;
    exact_functors_.clear();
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

  // Geometry data for `evaluate`: geometry g hangs on joint placement slot[g]
  // (-1: fixed in the world) at local placement local[g] (4, 4); its bounding
  // sphere has centre centres[g] (in that joint's frame, or the world) and
  // radius radii[g]. Pair k is bounded by its spheres (kind 0, radius sum
  // pair_radius[k]) or by sphere a against the world box lo[k]..hi[k] of the
  // fixed body b (kind 1, radius pair_radius[k]).
  void set_culling(IndexArray slot, Array local, Array centres, IndexArray kind,
                   Array pair_radius, Array lo, Array hi) {
    const py::ssize_t g = (py::ssize_t)shapes_.size(), p = (py::ssize_t)pairs_.size();
    if (slot.size() != g || local.size() != 16 * g || centres.size() != 3 * g ||
        kind.size() != p || pair_radius.size() != p || lo.size() != 3 * p || hi.size() != 3 * p)
      throw std::invalid_argument("culling arrays do not match the shapes and pairs");
    auto copy = [](auto& array, auto& out) {
      out.assign(array.data(), array.data() + array.size());
    };
    copy(slot, slot_);
    copy(local, local_);
    copy(centres, centres_);
    copy(kind, kind_);
    copy(pair_radius, pair_radius_);
    copy(lo, lo_);
    copy(hi, hi_);
    for (long long v : slot_) num_slots_ = std::max(num_slots_, (int)v + 1);
  }

  // Every pair at every sample, as CollisionWorld.distances: joint placements
  // (S, M, 4, 4); optional certified lower bounds (S, P) (an empty array for
  // none; NaN is no bound). A pair is queried when its sphere bound (or the
  // given bound, if larger) and then its box gap (box_gap) are below
  // `activation`. Returns (values (S, P): the distance where queried and
  // below `activation`, `activation` elsewhere; bounds (S, P): the distance
  // where queried (-inf for NaN), the best cheap bound elsewhere; and for the queried pairs below `activation` (or
  // NaN): their samples (H,), pairs (H,), normals (H, 3) and witness points
  // on the first body (H, 3)).
  py::tuple evaluate(Array joints, Array lower, double activation) {
    Queried q = run_query(joint_view(joints), lower, activation);
    const py::ssize_t h = (py::ssize_t)q.hs.size();
    IndexArray hit_s(h), hit_k(h);
    Array normals({h, (py::ssize_t)3}), points({h, (py::ssize_t)3});
    std::copy(q.hs.begin(), q.hs.end(), hit_s.mutable_data());
    std::copy(q.hk.begin(), q.hk.end(), hit_k.mutable_data());
    std::copy(q.hn.begin(), q.hn.end(), normals.mutable_data());
    std::copy(q.hp.begin(), q.hp.end(), points.mutable_data());
    return py::make_tuple(q.values, q.bounds, hit_s, hit_k, normals, points);
  }

  // `evaluate` followed by an exponential barrier of every pair, for the
  // optimiser's constraints (SignedDistances.barrier_hits): joint placements
  // (S, M, 4, 4), world-frame joint Jacobians (S, 6, N), lower bounds as in
  // `evaluate`, then per pair and sample the clearance (S, P) [m] and the
  // barrier's value at the activation distance (S, P), the constants c1, c2
  // [m] and scale, the deepest credible distance per pair (P,) [m] (deeper
  // EPA answers are garbage: the distance is clipped there and the pair gets
  // no gradient) and the joints between each pair's bodies (P, N) (+1 on the
  // second body's chain, -1 on the first's). With m = d - clearance the
  // barrier is -c1 (1 - exp(-m / c2)) for m >= 0 and its tangent -(c1/c2) m
  // below; pairs at or beyond `activation` take the given value. Returns
  // (values (S, P) times scale, bounds (S, P) as in `evaluate`, and for the
  // queried pairs below `activation`: samples (H,), pairs (H,) and gradients
  // (H, N), the barrier's slope times d(n . p)/dq, times scale).
  py::tuple evaluate_barrier(Array joints, Array jacobians, Array lower, double activation,
                             Array clearance, Array at_activation, double c1, double c2,
                             double scale, Array floor, Array chain) {
    const auto J = joint_view(joints);
    const py::ssize_t S = J.shape(0), P = (py::ssize_t)pairs_.size();
    if (jacobians.ndim() != 3 || jacobians.shape(0) != S || jacobians.shape(1) != 6)
      throw std::invalid_argument("jacobians must have shape (S, 6, N)");
    const py::ssize_t N = jacobians.shape(2);
    if (clearance.ndim() != 2 || clearance.shape(0) != S || clearance.shape(1) != P ||
        at_activation.ndim() != 2 || at_activation.shape(0) != S || at_activation.shape(1) != P)
      throw std::invalid_argument("clearance and at_activation must have shape (S, P)");
    if (floor.size() != P || chain.ndim() != 2 || chain.shape(0) != P || chain.shape(1) != N)
      throw std::invalid_argument("floor must have shape (P,) and chain (P, N)");
    Queried q = run_query(J, lower, activation);
    const auto& [values, bounds, hs, hk, hn, hp] = q;
    double* val = q.values.mutable_data();
    const double* clear = clearance.data();
    const double* inactive = at_activation.data();
    const double* deepest = floor.data();
    const double* jac = jacobians.data();
    const double* mask = chain.data();
    const double ratio = c1 / c2;
    // Every pair not queried below `activation` takes the value given for it.
    for (py::ssize_t at = 0; at < S * P; ++at) val[at] = inactive[at] * scale;
    std::vector<long long> out_s, out_k;
    std::vector<double> grads;
    out_s.reserve(hs.size());
    out_k.reserve(hs.size());
    grads.reserve(hs.size() * N);
    for (size_t h = 0; h < hs.size(); ++h) {
      const py::ssize_t s = hs[h], k = hk[h], at = s * P + k;
      double d = q.bounds.data()[at];  // the distance queried (NaN: -inf)
      bool bogus = false;
      if (!(d >= deepest[k])) {  // -inf (a failed query) too
        d = deepest[k];
        bogus = true;
      }
      if (!(d < activation)) continue;  // keeps the value at the activation distance
      const double m = d - clear[at];
      double slope;
      if (m >= 0) {
        const double e = std::exp(-m / c2);
        val[at] = (-c1 * (1.0 - e)) * scale;
        slope = -ratio * e;
      } else {
        val[at] = (-ratio * m) * scale;
        slope = -ratio;
      }
      if (bogus) continue;
      const double* n = &hn[3 * h];
      const double* p = &hp[3 * h];
      // d(n . p)/dq for p fixed on its body: n^T J_lin + (p x n)^T J_ang.
      const double c[3] = {p[1] * n[2] - p[2] * n[1], p[2] * n[0] - p[0] * n[2],
                           p[0] * n[1] - p[1] * n[0]};
      const double* Js = jac + s * 6 * N;
      const double weight = slope * scale;
      for (py::ssize_t j = 0; j < N; ++j) {
        const double row = (n[0] * Js[j] + n[1] * Js[N + j] + n[2] * Js[2 * N + j]) +
                           (c[0] * Js[3 * N + j] + c[1] * Js[4 * N + j] + c[2] * Js[5 * N + j]);
        grads.push_back(weight * (row * mask[k * N + j]));
      }
      out_s.push_back(s);
      out_k.push_back(k);
    }
    const py::ssize_t H = (py::ssize_t)out_s.size();
    IndexArray hit_s(H), hit_k(H);
    Array gradients({H, N});
    std::copy(out_s.begin(), out_s.end(), hit_s.mutable_data());
    std::copy(out_k.begin(), out_k.end(), hit_k.mutable_data());
    std::copy(grads.begin(), grads.end(), gradients.mutable_data());
    return py::make_tuple(values, bounds, hit_s, hit_k, gradients);
  }

  // Certified lower bounds for the verifier (CollisionWorld.clearance_bounds_many):
  // joint placements (S, M, 4, 4) and the bound each pair needs (S, P) [m].
  // A pair's bound is its sphere bound, then its box gap, then its distance,
  // each computed only where the cheaper one is below what it needs. Returns
  // (bounds (S, P), queried (S, P): the distance where it was computed, NaN
  // elsewhere; a query that fails (NaN) gives -inf in both).
  py::tuple clearance(Array joints, Array needed) {
    const auto J = joint_view(joints);
    const py::ssize_t S = J.shape(0), P = (py::ssize_t)pairs_.size();
    if (needed.ndim() != 2 || needed.shape(0) != S || needed.shape(1) != P)
      throw std::invalid_argument("needed bounds must have shape (S, P)");
    const double* need = needed.data();
    const double nan = std::numeric_limits<double>::quiet_NaN();
    Array bounds({S, P}), queried({S, P});
    double* bnd = bounds.mutable_data();
    double* qd = queried.mutable_data();
    {
      py::gil_scoped_release release;
      Scratch scratch(shapes_.size());
      auto& [world, centre, placed] = scratch;
      coal::DistanceResult result;
      for (py::ssize_t s = 0; s < S; ++s) {
        sphere_centres(J, s, centre, placed);
        for (py::ssize_t k = 0; k < P; ++k) {
          const py::ssize_t at = s * P + k;
          double bound = sphere_bound(centre, k);
          qd[at] = nan;
          bnd[at] = bound;
          if (!(bound < need[at])) continue;
          const auto [a, b] = pairs_[k];
          place(J, s, a, world, placed);
          place(J, s, b, world, placed);
          bound = std::max(bound, box_gap(world[a], a, world[b], b));
          bnd[at] = bound;
          if (!(bound < need[at])) continue;
          result.clear();
          const double d = functors_[k](world[a], world[b], requests_[k], result);
          // A failed query (NaN) bounds nothing: -inf, a collision unless meshes clear it.
          qd[at] = std::isnan(d) ? -std::numeric_limits<double>::infinity() : d;
          bnd[at] = std::isnan(d) ? qd[at] : std::max(bound, d);
        }
      }
    }
    return py::make_tuple(bounds, queried);
  }

  // Index of the first sample, in order, at which some pair collides on
  // these shapes, or -1: joint placements (S, M, 4, 4). Pairs whose spheres
  // or oriented boxes are apart are not queried; the others get Coal's
  // boolean collision test (without contact information, GJK stopping once
  // it separates the shapes: the same yes or no as Pinocchio's). With
  // `exact`, a collision of hulls that have exact meshes (set_exact_mesh)
  // counts only if the meshes collide too: the exact-geometry answer (the
  // hulls contain their meshes, so pairs whose hulls are apart are apart).
  int first_collision(Array joints, bool exact) {
    const auto J = joint_view(joints);
    const py::ssize_t S = J.shape(0), P = (py::ssize_t)pairs_.size();
    py::gil_scoped_release release;
    if (collision_functors_.empty()) {
      for (const auto& [a, b] : pairs_)
        collision_functors_.emplace_back(shapes_[a].get(), shapes_[b].get());
    }
    if (exact && exact_functors_.empty()) {
      for (const auto& [a, b] : pairs_) {
        const coal::CollisionGeometry* ea = exact_[a] ? exact_[a].get() : shapes_[a].get();
        const coal::CollisionGeometry* eb = exact_[b] ? exact_[b].get() : shapes_[b].get();
        exact_functors_.emplace_back(ea, eb);
      }
    }
    Scratch scratch(shapes_.size());
    auto& [world, centre, placed] = scratch;
    // A yes-or-no test: no contact (so no EPA on colliding pairs) and GJK
    // stops as soon as it proves the shapes apart (distance_upper_bound 0),
    // instead of converging on their distance.
    coal::CollisionRequest request(coal::NO_REQUEST, 1);
    request.distance_upper_bound = 0.0;
    coal::CollisionResult result;
    for (py::ssize_t s = 0; s < S; ++s) {
      sphere_centres(J, s, centre, placed);
      for (py::ssize_t k = 0; k < P; ++k) {
        if (sphere_bound(centre, k) > 0.0) continue;
        const auto [a, b] = pairs_[k];
        place(J, s, a, world, placed);
        place(J, s, b, world, placed);
        if (box_gap(world[a], a, world[b], b) > 0.0) continue;
        result.clear();
        if (collision_functors_[k](world[a], world[b], request, result) == 0) continue;
        if (!exact || (!exact_[a] && !exact_[b])) return (int)s;
        result.clear();
        if (exact_functors_[k](world[a], world[b], request, result) > 0) return (int)s;
      }
    }
    return -1;
  }

  int num_shapes() const { return (int)shapes_.size(); }
  bool box_culling() const { return box_culling_; }
  void set_box_culling(bool on) { box_culling_ = on; }
  int num_pairs() const { return (int)pairs_.size(); }

 private:
  // Per-call buffers of the culling: world placements, sphere centres, and
  // whether each shape is placed yet at the current sample.
  struct Scratch {
    explicit Scratch(size_t shapes) : world(shapes), centre(3 * shapes), placed(shapes) {}
    std::vector<coal::Transform3s> world;
    std::vector<double> centre;
    std::vector<char> placed;
  };

  // What `query` found: values and bounds (S, P), and the queried pairs
  // below the activation distance (samples, pairs, normals, witness points).
  struct Queried {
    Array values, bounds;
    std::vector<long long> hs, hk;
    std::vector<double> hn, hp;
  };

  // `query` on checked inputs, without the GIL: the shared part of
  // `evaluate` and `evaluate_barrier`.
  template <typename View>
  Queried run_query(const View& J, const Array& lower, double activation) {
    const py::ssize_t S = J.shape(0), P = (py::ssize_t)pairs_.size();
    const bool have_lower = lower.size() > 0;
    if (have_lower && (lower.ndim() != 2 || lower.shape(0) != S || lower.shape(1) != P))
      throw std::invalid_argument("lower bounds must have shape (S, P)");
    Queried q{Array({S, P}), Array({S, P}), {}, {}, {}, {}};
    double* val = q.values.mutable_data();
    double* bnd = q.bounds.mutable_data();
    const double* low = have_lower ? lower.data() : nullptr;
    {
      py::gil_scoped_release release;
      query(J, low, activation, val, bnd, q.hs, q.hk, q.hn, q.hp);
    }
    return q;
  }

  // The loop of `evaluate` (no Python objects: runs without the GIL).
  template <typename View>
  void query(const View& J, const double* low, double activation, double* val, double* bnd,
             std::vector<long long>& hs, std::vector<long long>& hk, std::vector<double>& hn,
             std::vector<double>& hp) {
    const py::ssize_t S = J.shape(0), P = (py::ssize_t)pairs_.size();
    const bool cull = std::isfinite(activation);
    Scratch scratch(shapes_.size());
    auto& [world, centre, placed] = scratch;
    coal::DistanceResult result;
    for (py::ssize_t s = 0; s < S; ++s) {
      sphere_centres(J, s, centre, placed);
      for (py::ssize_t k = 0; k < P; ++k) {
        const py::ssize_t at = s * P + k;
        double bound = -std::numeric_limits<double>::infinity();
        const auto [a, b] = pairs_[k];
        val[at] = activation;
        if (cull) {
          // A given bound that clears the pair already is kept as it is
          // (most pairs, most calls); else the spheres may do better.
          if (low != nullptr && low[at] >= activation) {
            bnd[at] = low[at];
            continue;
          }
          bound = sphere_bound(centre, k);
          if (low != nullptr && low[at] > bound) bound = low[at];  // NaN: no bound
        }
        bnd[at] = bound;
        if (!(bound < activation)) continue;
        place(J, s, a, world, placed);
        place(J, s, b, world, placed);
        if (cull && box_culling_) {
          const double gap = box_gap(world[a], a, world[b], b);
          if (gap > bound) bnd[at] = bound = gap;
          if (!(bound < activation)) continue;
        }
        result.clear();
        const double d = functors_[k](world[a], world[b], requests_[k], result);
        bnd[at] = std::isnan(d) ? -std::numeric_limits<double>::infinity() : d;
        if (d >= activation) continue;
        val[at] = d;
        hs.push_back(s);
        hk.push_back(k);
        for (int c = 0; c < 3; ++c) {
          hn.push_back(result.normal[c]);
          hp.push_back(result.nearest_points[0][c]);
        }
      }
    }
  }

  // Checked view of joint placements (S, M, 4, 4) for the culling calls.
  py::detail::unchecked_reference<double, 4> joint_view(const Array& joints) const {
    if (slot_.empty() && !shapes_.empty()) throw std::logic_error("set_culling was not called");
    if (joints.ndim() != 4) throw std::invalid_argument("joint placements must have shape (S, M, 4, 4)");
    auto J = joints.unchecked<4>();
    if (J.shape(1) < num_slots_ || J.shape(2) != 4 || J.shape(3) != 4)
      throw std::invalid_argument("joint placements must have shape (S, M, 4, 4)");
    return J;
  }

  // World centres of the bounding spheres at sample s (rotation times
  // centre, plus translation); marks every shape as not yet placed.
  template <typename View>
  void sphere_centres(const View& J, py::ssize_t s, std::vector<double>& centre,
                      std::vector<char>& placed) const {
    for (size_t g = 0; g < shapes_.size(); ++g) {
      placed[g] = 0;
      const long long j = slot_[g];
      const double* c = &centres_[3 * g];
      for (int r = 0; r < 3; ++r) {
        centre[3 * g + r] = j < 0 ? c[r]
                                  : J(s, j, r, 0) * c[0] + J(s, j, r, 1) * c[1] +
                                        J(s, j, r, 2) * c[2] + J(s, j, r, 3);
      }
    }
  }

  // Sphere-sphere (kind 0) or sphere-world box (kind 1) bound of pair k.
  double sphere_bound(const std::vector<double>& centre, py::ssize_t k) const {
    const auto [a, b] = pairs_[k];
    const double* ca = &centre[3 * a];
    double v[3];
    for (int r = 0; r < 3; ++r) {
      if (kind_[k] == 0) {
        v[r] = ca[r] - centre[3 * b + r];
      } else {
        v[r] = std::max(std::max(lo_[3 * k + r] - ca[r], ca[r] - hi_[3 * k + r]), 0.0);
      }
    }
    return std::sqrt((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]) - pair_radius_[k];
  }

  template <typename View>
  void place(const View& J, py::ssize_t s, int g, std::vector<coal::Transform3s>& world,
             std::vector<char>& placed) const {
    if (!placed[g]) {
      world[g] = transform_of(J, s, g);
      placed[g] = 1;
    }
  }

  int add(std::shared_ptr<coal::CollisionGeometry> shape) {
    shape->computeLocalAABB();
    const coal::AABB& box = shape->aabb_local;
    box_centre_.push_back(0.5 * (box.min_ + box.max_));
    box_half_.push_back(0.5 * (box.max_ - box.min_));
    shapes_.push_back(std::move(shape));
    exact_.push_back(nullptr);
    return (int)shapes_.size() - 1;
  }

  // A lower bound on the distance between shapes a and b placed at ta and
  // tb: the largest gap between their oriented bounding boxes (the local
  // AABBs, which contain the shapes) along the boxes' six face normals.
  // Projections onto a unit axis shrink distances, so each gap is a lower
  // bound (the separating-axis test, without the nine edge axes). Much
  // cheaper than a GJK query; it clears the elongated links that their
  // bounding spheres do not.
  double box_gap(const coal::Transform3s& ta, int a, const coal::Transform3s& tb, int b) const {
    const coal::Matrix3s& ra = ta.getRotation();
    const coal::Matrix3s& rb = tb.getRotation();
    const coal::Vec3s d = (rb * box_centre_[b] + tb.getTranslation()) -
                          (ra * box_centre_[a] + ta.getTranslation());
    const coal::Matrix3s c = ra.transpose() * rb;  // b's axes in a's frame
    const coal::Vec3s da = ra.transpose() * d, db = rb.transpose() * d;
    const coal::Vec3s& ea = box_half_[a];
    const coal::Vec3s& eb = box_half_[b];
    double gap = -std::numeric_limits<double>::infinity();
    for (int i = 0; i < 3; ++i) {
      const double reach_b = eb[0] * std::abs(c(i, 0)) + eb[1] * std::abs(c(i, 1)) +
                             eb[2] * std::abs(c(i, 2));
      gap = std::max(gap, std::abs(da[i]) - ea[i] - reach_b);
      const double reach_a = ea[0] * std::abs(c(0, i)) + ea[1] * std::abs(c(1, i)) +
                             ea[2] * std::abs(c(2, i));
      gap = std::max(gap, std::abs(db[i]) - eb[i] - reach_a);
    }
    return gap;
  }

  // World placement of geometry g at sample s: joint placement times local placement.
  template <typename View>
  coal::Transform3s transform_of(const View& J, py::ssize_t s, int g) const {
    const double* m = &local_[16 * g];
    const long long j = slot_[g];
    coal::Matrix3s R;
    coal::Vec3s t;
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        R(r, c) = j < 0 ? m[4 * r + c]
                        : J(s, j, r, 0) * m[c] + J(s, j, r, 1) * m[4 + c] + J(s, j, r, 2) * m[8 + c];
      }
      t[r] = j < 0 ? m[4 * r + 3]
                   : J(s, j, r, 0) * m[3] + J(s, j, r, 1) * m[7] + J(s, j, r, 2) * m[11] +
                         J(s, j, r, 3);
    }
    return coal::Transform3s(R, t);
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

  std::vector<long long> slot_, kind_;
  std::vector<double> local_, centres_, pair_radius_, lo_, hi_;
  int num_slots_ = 0;
  coal::DistanceRequest request_;  // the template of every pair's request
  std::vector<coal::DistanceRequest> requests_;
  std::vector<std::shared_ptr<coal::CollisionGeometry>> shapes_;
  std::vector<coal::ComputeDistance> functors_;
  std::vector<coal::ComputeCollision> collision_functors_;  // built on first use
  std::vector<std::shared_ptr<coal::CollisionGeometry>> exact_;  // meshes of hulls, or null
  std::vector<coal::ComputeCollision> exact_functors_;  // exact shapes' tests, built on first use
  std::vector<std::pair<int, int>> pairs_;
  std::vector<coal::Vec3s> box_centre_, box_half_;  // local AABB of each shape
  bool box_culling_ = true;  // box_gap after the spheres (off: spheres only)
};

PYBIND11_MODULE(_coal_batch, m) {
  m.doc() = "Batched Coal distance queries (see varplan_pin.geometry.world).";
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
      .def("set_culling", &BatchDistance::set_culling)
      .def("evaluate", &BatchDistance::evaluate)
      .def("evaluate_barrier", &BatchDistance::evaluate_barrier)
      .def("clearance", &BatchDistance::clearance)
      .def("first_collision", &BatchDistance::first_collision, py::arg("joints"),
           py::arg("exact") = false)
      .def("set_exact_mesh", &BatchDistance::set_exact_mesh)
      .def_property("box_culling", &BatchDistance::box_culling, &BatchDistance::set_box_culling)
      .def_property_readonly("num_shapes", &BatchDistance::num_shapes)
      .def_property_readonly("num_pairs", &BatchDistance::num_pairs);
}
