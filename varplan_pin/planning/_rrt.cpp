// RRT-Connect in joint space for varplan_pin.planning.sampling.
//
// The same algorithm, step for step and operation for operation, as the
// Python loop in sampling.py (`_rrt_connect_python`), which stays as the
// fallback: nearest node in the infinity norm (the first of ties), steering
// by at most `max_extension` in every joint, edges checked at configurations
// `edge_step` apart (the far end first, then by bisection), the smaller tree
// extended by each sample, the random samples given by the caller. The
// trees, the nearest-node queries and the loop run here; each edge's
// configurations go to the caller's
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
  // `count` nodes, node-major, and their parents (-1 at a root).
  Tree(const double* nodes, const long long* parents, long long count, int n)
      : n(n), nodes(nodes, nodes + count * n), parents(parents, parents + count) {}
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

// Rows of a node array: a vector (N,) is one node, a matrix (K, N) K nodes.
long long rows_of(const Array& q) { return q.ndim() == 1 ? 1 : (long long)q.shape(0); }

using Parents = py::array_t<long long, py::array::c_style | py::array::forcecast>;

Tree make_tree(const Array& nodes, const Parents& parents, int n) {
  const long long count = rows_of(nodes);
  if (parents.ndim() != 1 || parents.shape(0) != count)
    throw std::invalid_argument("a tree needs one parent a node");
  const long long* p = parents.data();
  for (long long i = 0; i < count; ++i)
    if (p[i] < -1 || p[i] >= i) throw std::invalid_argument("a parent must come before its node");
  return Tree(nodes.data(), p, count, n);
}

py::tuple export_tree(const Tree& tree) {
  Array nodes({(py::ssize_t)tree.size(), (py::ssize_t)tree.n});
  std::copy(tree.nodes.begin(), tree.nodes.end(), nodes.mutable_data());
  Parents parents({(py::ssize_t)tree.size()});
  std::copy(tree.parents.begin(), tree.parents.end(), parents.mutable_data());
  return py::make_tuple(nodes, parents);
}

// Grows the start and goal trees (nodes (K, N) or (N,), parents (K,), -1 at
// the roots) over the rows of `samples`: each sample extends the smaller tree
// (the start tree on a tie), which the other then tries to connect to.
// Returns (path (P, N) or None, samples used, edge checks,
// start tree, goal tree), a tree as (nodes, parents): a search that found
// nothing goes on from them with further samples.
py::tuple rrt_connect(Array start_nodes, Parents start_parents, Array goal_nodes,
                      Parents goal_parents, Array samples, double max_extension, double edge_step,
                      py::function first_in_collision, double time_limit) {
  if (start_nodes.ndim() < 1 || start_nodes.ndim() > 2 || goal_nodes.ndim() < 1 ||
      goal_nodes.ndim() > 2 ||
      start_nodes.shape(start_nodes.ndim() - 1) != goal_nodes.shape(goal_nodes.ndim() - 1) ||
      rows_of(start_nodes) < 1 || rows_of(goal_nodes) < 1)
    throw std::invalid_argument("the tree nodes must be (N,) or (K, N) of one N, K >= 1");
  const int n = (int)start_nodes.shape(start_nodes.ndim() - 1);
  if (samples.ndim() != 2 || samples.shape(1) != n)
    throw std::invalid_argument("samples must have shape (S, N)");
  if (!(max_extension > 0.0) || !(edge_step > 0.0))
    throw std::invalid_argument("max_extension and edge_step must be positive");
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(std::max(0.0, time_limit)));
  Tree start_tree = make_tree(start_nodes, start_parents, n);
  Tree goal_tree = make_tree(goal_nodes, goal_parents, n);
  Search search(n, max_extension, edge_step, std::move(first_in_collision));
  const double* s = samples.data();
  const long long count = samples.shape(0);
  long long used = 0;
  for (long long k = 0; k < count; ++k) {
    if (std::chrono::steady_clock::now() > deadline) break;
    used = k + 1;
    const double* target = s + k * n;
    // The smaller tree extends: a tree in a narrow pocket (a grasp inside a
    // cage) then gets the samples it needs instead of every other one.
    const bool start_smaller = start_tree.size() <= goal_tree.size();
    Tree* a = start_smaller ? &start_tree : &goal_tree;
    Tree* b = start_smaller ? &goal_tree : &start_tree;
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
        return py::make_tuple(path, used, search.edge_checks, export_tree(start_tree),
                              export_tree(goal_tree));
      }
    }
  }
  return py::make_tuple(py::none(), used, search.edge_checks, export_tree(start_tree),
                        export_tree(goal_tree));
}

}  // namespace

PYBIND11_MODULE(_rrt, m) {
  m.doc() = "RRT-Connect in joint space (see varplan_pin.planning.sampling).";
  m.def("rrt_connect", &rrt_connect, py::arg("start_nodes"), py::arg("start_parents"),
        py::arg("goal_nodes"), py::arg("goal_parents"), py::arg("samples"),
        py::arg("max_extension"), py::arg("edge_step"), py::arg("first_in_collision"),
        py::arg("time_limit"));
}
