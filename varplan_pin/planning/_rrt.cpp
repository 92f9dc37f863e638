// RRT-Connect in joint space for varplan_pin.planning.sampling.
//
// The same algorithm, step for step and operation for operation, as the
// Python loop in sampling.py (`_rrt_connect_python`), which stays as the
// fallback: nearest node in the infinity norm (the first of ties), steering
// by at most `max_extension` in every joint, edges checked at configurations
// `edge_step` apart (the far end first, then by bisection), the random
// samples given by the caller. The trees, the nearest-node queries and the
// loop run here; each edge's configurations go to the caller's
// `first_in_collision` (one call an edge, the exact-geometry check). Built
// with -ffp-contract=off so that the arithmetic rounds as numpy's does.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>
#include <vector>

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

namespace {

// k / steps for k = steps, then the midpoints of ever finer halvings, then
// the rest (sampling._bisection_order).
std::vector<double> bisection_order(long long steps) {
  if (steps <= 0) return {1.0};
  std::vector<long long> order{steps};
  std::vector<char> seen(steps + 1, 0);
  seen[0] = seen[steps] = 1;
  long long width = steps;
  while (width > 1) {
    width = (width + 1) / 2;
    for (long long k = width; k < steps; k += width) {
      if (!seen[k]) {
        seen[k] = 1;
        order.push_back(k);
      }
    }
  }
  for (long long k = 1; k < steps; ++k)
    if (!seen[k]) order.push_back(k);
  std::vector<double> t(order.size());
  for (size_t i = 0; i < order.size(); ++i) t[i] = (double)order[i] / (double)steps;
  return t;
}

struct Tree {
  // `count` roots, node-major (parents -1).
  Tree(const double* roots, long long count, int n)
      : n(n), nodes(roots, roots + count * n), parents(count, -1) {}
  int n;
  std::vector<double> nodes;  // node-major, n joints each
  std::vector<long long> parents;

  long long size() const { return (long long)parents.size(); }
  const double* node(long long i) const { return &nodes[i * n]; }
  void add(const std::vector<double>& q, long long parent) {
    nodes.insert(nodes.end(), q.begin(), q.end());
    parents.push_back(parent);
  }
  // Nearest node to q in the infinity norm; the first of ties.
  long long nearest(const double* q) const {
    long long best_index = 0;
    double best = std::numeric_limits<double>::infinity();
    for (long long i = 0; i < size(); ++i) {
      const double* x = node(i);
      double d = 0.0;
      for (int j = 0; j < n && d < best; ++j) d = std::max(d, std::abs(x[j] - q[j]));
      if (d < best) {
        best = d;
        best_index = i;
      }
    }
    return best_index;
  }
};

enum Status { kTrapped, kAdvanced, kReached };

class Search {
 public:
  Search(int n, double max_extension, double edge_step, py::function first_in_collision)
      : n_(n), max_extension_(max_extension), edge_step_(edge_step),
        first_in_collision_(std::move(first_in_collision)) {}

  long long edge_checks = 0;

  bool edge_free(const double* a, const double* b) {
    double span = 0.0;
    for (int j = 0; j < n_; ++j) span = std::max(span, std::abs(b[j] - a[j]));
    const long long steps = (long long)std::ceil(span / edge_step_);
    auto found = orders_.find(steps);
    if (found == orders_.end()) found = orders_.emplace(steps, bisection_order(steps)).first;
    const std::vector<double>& t = found->second;
    Array qs({(py::ssize_t)t.size(), (py::ssize_t)n_});
    auto out = qs.mutable_unchecked<2>();
    for (size_t i = 0; i < t.size(); ++i)
      for (int j = 0; j < n_; ++j) out(i, j) = a[j] + t[i] * (b[j] - a[j]);
    ++edge_checks;
    return first_in_collision_(qs).cast<long long>() < 0;
  }

  Status extend(Tree& tree, const double* q) {
    const long long i = tree.nearest(q);
    const double* near = tree.node(i);
    double span = 0.0;
    for (int j = 0; j < n_; ++j) span = std::max(span, std::abs(q[j] - near[j]));
    const bool whole = span <= max_extension_;
    std::vector<double> next(n_);
    for (int j = 0; j < n_; ++j)
      next[j] = whole ? q[j] : near[j] + (q[j] - near[j]) * (max_extension_ / span);
    if (!edge_free(near, next.data())) return kTrapped;
    // `near` may move when the tree grows: decide before adding.
    bool close = whole;
    if (!close) {
      close = true;
      for (int j = 0; j < n_ && close; ++j)
        close = std::abs(next[j] - q[j]) <= 1e-8 + 1e-5 * std::abs(q[j]);
    }
    tree.add(next, i);
    return close ? kReached : kAdvanced;
  }

  Status connect(Tree& tree, const double* q) {
    Status status = kAdvanced;
    while (status == kAdvanced) status = extend(tree, q);
    return status;
  }

 private:
  int n_;
  double max_extension_, edge_step_;
  py::function first_in_collision_;
  std::map<long long, std::vector<double>> orders_;
};

std::vector<long long> branch(const Tree& tree, long long i) {
  std::vector<long long> out;
  for (; i != -1; i = tree.parents[i]) out.push_back(i);
  return out;
}

// Rows of a root array: a vector (N,) is one root, a matrix (K, N) K roots.
long long roots_of(const Array& q) { return q.ndim() == 1 ? 1 : (long long)q.shape(0); }

// Returns (path (K, N) or None, samples used, edge checks). q_start and q_goal
// are the roots of their trees: one configuration (N,) or several (K, N).
py::tuple rrt_connect(Array q_start, Array q_goal, Array samples, double max_extension,
                      double edge_step, py::function first_in_collision, double time_limit) {
  if (q_start.ndim() < 1 || q_start.ndim() > 2 || q_goal.ndim() < 1 || q_goal.ndim() > 2 ||
      q_start.shape(q_start.ndim() - 1) != q_goal.shape(q_goal.ndim() - 1) ||
      roots_of(q_start) < 1 || roots_of(q_goal) < 1)
    throw std::invalid_argument("q_start and q_goal must be (N,) or (K, N) of one N, K >= 1");
  const int n = (int)q_start.shape(q_start.ndim() - 1);
  if (samples.ndim() != 2 || samples.shape(1) != n)
    throw std::invalid_argument("samples must have shape (S, N)");
  if (!(max_extension > 0.0) || !(edge_step > 0.0))
    throw std::invalid_argument("max_extension and edge_step must be positive");
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(std::max(0.0, time_limit)));
  Tree start_tree(q_start.data(), roots_of(q_start), n);
  Tree goal_tree(q_goal.data(), roots_of(q_goal), n);
  Tree* a = &start_tree;
  Tree* b = &goal_tree;
  Search search(n, max_extension, edge_step, std::move(first_in_collision));
  const double* s = samples.data();
  const long long count = samples.shape(0);
  long long used = 0;
  for (long long k = 0; k < count; ++k) {
    if (std::chrono::steady_clock::now() > deadline) break;
    used = k + 1;
    const double* target = s + k * n;
    if (search.extend(*a, target) != kTrapped) {
      if (search.connect(*b, a->node(a->size() - 1)) == kReached) {
        const std::vector<long long> from_a = branch(*a, a->size() - 1);
        const std::vector<long long> from_b = branch(*b, b->size() - 1);
        // a's branch from its root, then b's without the joining node.
        std::vector<const double*> rows;
        for (auto it = from_a.rbegin(); it != from_a.rend(); ++it) rows.push_back(a->node(*it));
        for (size_t i = 1; i < from_b.size(); ++i) rows.push_back(b->node(from_b[i]));
        if (a != &start_tree) std::reverse(rows.begin(), rows.end());
        Array path({(py::ssize_t)rows.size(), (py::ssize_t)n});
        auto out = path.mutable_unchecked<2>();
        for (size_t i = 0; i < rows.size(); ++i)
          for (int j = 0; j < n; ++j) out(i, j) = rows[i][j];
        return py::make_tuple(path, used, search.edge_checks);
      }
    }
    std::swap(a, b);
  }
  return py::make_tuple(py::none(), used, search.edge_checks);
}

}  // namespace

PYBIND11_MODULE(_rrt, m) {
  m.doc() = "RRT-Connect in joint space (see varplan_pin.planning.sampling).";
  m.def("rrt_connect", &rrt_connect, py::arg("q_start"), py::arg("q_goal"), py::arg("samples"),
        py::arg("max_extension"), py::arg("edge_step"), py::arg("first_in_collision"),
        py::arg("time_limit"));
}
