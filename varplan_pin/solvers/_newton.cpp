// The augmented Lagrangian's inner minimisation, compiled (see
// varplan_pin/solvers/augmented_lagrangian.py, `_projected_newton`).
//
// The Python loop spends more time in its numpy calls on small arrays (a
// dozen control points) than in the obstacle distances. Here the loop, the
// objective (action plus slope deviation) with its Hessian model, and the
// assembly of the augmented Lagrangian's value, gradient and Gauss-Newton
// Hessian run in C++. The constraints are evaluated here too where they have
// a compiled form (`Constraints`: fixed or compiled-kinematics ends, the
// signed-distance barrier of the batched Coal queries); otherwise they stay
// with the Python problem, asked through two callbacks per point (their
// values; their Jacobians with the end conditions' curvature), so every end
// condition and distance measure works. The steps, tests and constants are
// those of the Python loop; the arithmetic is Eigen's, so iterates agree with
// it to rounding.
#include <pybind11/eigen.h>
#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace py = pybind11;
using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vector = Eigen::VectorXd;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using IndexArray = py::array_t<long long, py::array::c_style | py::array::forcecast>;

namespace {

Eigen::Map<const Matrix> matrix_of(const Array& a, const char* name) {
  if (a.ndim() != 2) throw std::invalid_argument(std::string(name) + " must be 2-D");
  return Eigen::Map<const Matrix>(a.data(), a.shape(0), a.shape(1));
}

Eigen::Map<const Vector> vector_of(const Array& a) {
  return Eigen::Map<const Vector>(a.data(), a.size());
}

// f(P) = 1/2 sum_j w_j p_j^T A p_j + lambda Phi_s(P) (Problem.objective) and
// its Gauss-Newton Hessian model (Problem.objective_hessian).
class Objective {
 public:
  Objective(Array action, Array weights, Array basis_d1, Array quad_weights, double slope_weight,
            double eps)
      : A_(matrix_of(action, "action")),
        w_(vector_of(weights)),
        D1_(matrix_of(basis_d1, "basis_d1")),
        qw_(vector_of(quad_weights)),
        lambda_(slope_weight),
        eps_(eps) {
    M_ = A_.rows();
    N_ = w_.size();
    if (A_.cols() != M_ || D1_.cols() != M_ || qw_.size() != D1_.rows())
      throw std::invalid_argument("objective matrices of inconsistent sizes");
    slope_rows_ = D1_;
    slope_rows_.col(M_ - 1).array() -= 1.0;
    slope_rows_.col(0).array() += 1.0;
    slope_outer_.resize(slope_rows_.rows(), M_ * M_);
    for (Eigen::Index q = 0; q < slope_rows_.rows(); ++q)
      for (Eigen::Index a = 0; a < M_; ++a)
        for (Eigen::Index b = 0; b < M_; ++b)
          slope_outer_(q, a * M_ + b) = slope_rows_(q, a) * slope_rows_(q, b);
  }

  // Value and gradient (row-major control points, (M N,)).
  double value_and_gradient(const Eigen::Ref<const Vector>& x, Vector& grad) const {
    return evaluate(x, &grad);
  }

  // Value alone (a line search's trial point).
  double value(const Eigen::Ref<const Vector>& x) const { return evaluate(x, nullptr); }

  // Adds the Hessian model at x to hess (M N x M N).
  void add_hessian(const Eigen::Ref<const Vector>& x, Matrix& hess) const {
    Eigen::Map<const Matrix> p(x.data(), M_, N_);
    for (Eigen::Index a = 0; a < M_; ++a)
      for (Eigen::Index b = 0; b < M_; ++b)
        for (Eigen::Index j = 0; j < N_; ++j) hess(a * N_ + j, b * N_ + j) += A_(a, b) * w_(j);
    if (lambda_ <= 0) return;
    Matrix r = slope_rows_ * p;
    Matrix weights = (r.array() * r.array() + eps_ * eps_).sqrt().inverse().colwise() * qw_.array();
    // Blocks sum_q weights[q, j] c_q c_q^T (c_q the slope rows), all joints at once.
    Matrix blocks = weights.transpose() * slope_outer_;  // (N, M M)
    for (Eigen::Index j = 0; j < N_; ++j)
      for (Eigen::Index a = 0; a < M_; ++a)
        for (Eigen::Index b = 0; b < M_; ++b)
          hess(a * N_ + j, b * N_ + j) += lambda_ * blocks(j, a * M_ + b);
  }

  Eigen::Index num_points() const { return M_; }
  Eigen::Index num_joints() const { return N_; }

 private:
  // The value, and the gradient into *grad unless it is null.
  double evaluate(const Eigen::Ref<const Vector>& x, Vector* grad) const {
    Eigen::Map<const Matrix> p(x.data(), M_, N_);
    Matrix hp = A_ * p;
    Matrix g = hp * w_.asDiagonal();
    double action = 0.5 * (p.array() * g.array()).sum();
    if (lambda_ > 0) {
      Matrix r = slope_rows_ * p;  // D1 p - (p_last - p_first)
      Matrix root = (r.array() * r.array() + eps_ * eps_).sqrt();
      double phi = qw_.dot((root.array() - eps_).rowwise().sum().matrix());
      action += lambda_ * phi;
      if (grad == nullptr) return action;
      Matrix dr = (r.array() / root.array()).colwise() * qw_.array();
      Matrix g_phi = D1_.transpose() * dr;
      Eigen::RowVectorXd total = dr.colwise().sum();
      g_phi.row(M_ - 1) -= total;
      g_phi.row(0) += total;
      g += lambda_ * g_phi;
    }
    if (grad != nullptr) *grad = Eigen::Map<const Vector>(g.data(), M_ * N_);
    return action;
  }

  Matrix A_;
  Vector w_;
  Matrix D1_;
  Vector qw_;
  double lambda_, eps_;
  Matrix slope_rows_;
  Matrix slope_outer_;  // (Q, M M): c_q c_q^T of each slope row, row-major
  Eigen::Index M_ = 0, N_ = 0;
};

// The constraints of a transcription at one point, as the Python problem
// gives them (Problem.equalities, Problem.inequalities with the distance
// measure's barrier, and the curvature of Problem.equality_curvature).
struct Evaluation {
  Vector x;
  Vector h;             // (m,) scaled end residuals, start then goal
  Matrix jh;            // (m, M N)
  Vector g;             // (S P,) obstacle constraints (row-major (S, P))
  py::object values;    // (S, P) the barrier values, as returned
  IndexArray hit_s, hit_c;
  Array grads;          // (H, N)
  Array qs, bounds;     // the samples (S, N) and the bounds found there (S, P)
  bool valid = false;
};

// One end condition: a fixed configuration (residual q - q0, Jacobian I) or
// a target of the compiled kinematics (`residual_and_jacobian` of
// varplan_pin.kinematics.kernel), its rows scaled by `scale`.
struct End {
  bool fixed = false;
  Vector q0;
  py::object kinematics;
  int code = 0, frame = 0;
  py::object target;
  Vector scale;  // empty: unscaled
  Vector curvature_scale;  // residual_scale: the rows of the Jacobian differences
  Eigen::Index rows = 0;
  // The Jacobian differences' derivatives D[i, m, j] (n, m n) at `near`, reused
  // within the problem's reuse radius (Problem._residual_hessians).
  Vector near;
  Matrix derivatives;
};

// The constraints of varplan_pin.transcription.Problem for the common case
// (ends fixed or with compiled kinematics, obstacles by the signed-distance
// barrier of the batched Coal queries, no path constraints), evaluated here
// instead of through Python callbacks: the kinematics and the batch are the
// problem's own extension objects, called directly. Same arithmetic as the
// Python problem, except the matrix products (Eigen's, not numpy's): values
// agree to rounding (tests compare them).
class Constraints {
 public:
  explicit Constraints(py::dict spec) {
    M_ = spec["num_points"].cast<Eigen::Index>();
    N_ = spec["num_joints"].cast<Eigen::Index>();
    for (auto item : spec["ends"].cast<py::list>()) ends_.push_back(end_of(item.cast<py::dict>()));
    if (ends_.size() != 2) throw std::invalid_argument("two ends expected");
    rows_ = ends_[0].rows + ends_[1].rows;
    reuse_ = spec["curvature_reuse"].cast<double>();
    step_ = spec["curvature_step"].cast<double>();
    if (!spec["obstacles"].is_none()) {
      py::dict o = spec["obstacles"].cast<py::dict>();
      obstacles_ = true;
      basis_ = matrix_of(o["basis"].cast<Array>(), "basis");
      lever_ = matrix_of(o["lever"].cast<Array>(), "lever");
      placements_ = o["kinematics"].attr("joint_placements_and_jacobians");
      barrier_ = o["batch"].attr("evaluate_barrier");
      moving_ = o["moving"];
      activation_ = o["activation"].cast<double>();
      clearance_ = o["clearance"];
      inactive_ = o["inactive"];
      c1_ = o["c1"].cast<double>();
      c2_ = o["c2"].cast<double>();
      scale_ = o["scale"].cast<double>();
      floor_ = o["floor"];
      chain_ = o["chain"];
      if (basis_.cols() != M_ || lever_.rows() != N_)
        throw std::invalid_argument("basis or lever of inconsistent sizes");
    }
  }

  // Lower bounds carried over from the last evaluation (Problem._last_bounds).
  void set_last_bounds(py::object last) {
    if (last.is_none()) {
      last_qs_ = Matrix();
      last_bounds_ = Matrix();
      return;
    }
    py::tuple t = last.cast<py::tuple>();
    last_qs_ = matrix_of(t[0].cast<Array>(), "qs");
    last_bounds_ = matrix_of(t[1].cast<Array>(), "bounds");
  }

  py::object last_bounds() const {
    if (!latest_.valid || !obstacles_) return py::none();
    return py::make_tuple(latest_.qs, latest_.bounds);
  }

  // The state at x: the last evaluation's if it was at x, else a new one.
  const Evaluation& at(const Vector& x) {
    if (latest_.valid && latest_.x.size() == x.size() && latest_.x == x) return latest_;
    if (kept_.valid && kept_.x.size() == x.size() && kept_.x == x) return kept_;
    evaluate(x);
    return latest_;
  }

  // Keeps the state at x (an accepted point) apart from later trial points.
  void keep(const Vector& x) {
    const Evaluation& e = at(x);
    if (&e != &kept_) kept_ = e;
  }

  const Evaluation& kept() const { return kept_; }

  // sum_m w_m Hess h_m(x) of the nonlinear ends, added to hess (M N x M N).
  void add_curvature(const Vector& x, const Vector& weights, Matrix& hess) {
    const Eigen::Index nx = M_ * N_;
    Eigen::Index row = 0;
    for (size_t e = 0; e < 2; ++e) {
      End& end = ends_[e];
      const Eigen::Index offset = e == 0 ? 0 : nx - N_;
      if (!end.fixed) {
        const Vector q = x.segment(offset, N_);
        if (end.near.size() != N_ || (end.near - q).cwiseAbs().maxCoeff() > reuse_) {
          Array raw = end.kinematics.attr("jacobian_differences")(end.code, end.frame, end.target,
                                                                  to_array(q), step_)
                          .cast<Array>();
          // (n, m, n) -> D[i, m, j] at (m, i n + j), times scale[m] / (2 step).
          const double* d = raw.data();
          end.derivatives.resize(end.rows, N_ * N_);
          for (Eigen::Index i = 0; i < N_; ++i)
            for (Eigen::Index m = 0; m < end.rows; ++m)
              for (Eigen::Index j = 0; j < N_; ++j)
                end.derivatives(m, i * N_ + j) =
                    d[(i * end.rows + m) * N_ + j] * end.curvature_scale(m) / (2 * step_);
          end.near = q;
        }
        const Vector w = weights.segment(row, end.rows);
        const Eigen::RowVectorXd flat = w.transpose() * end.derivatives;  // (n n,)
        for (Eigen::Index i = 0; i < N_; ++i)
          for (Eigen::Index j = 0; j < N_; ++j)
            hess(offset + i, offset + j) += 0.5 * (flat(i * N_ + j) + flat(j * N_ + i));
      }
      row += end.rows;
    }
  }

  // For tests: (h, jh, g, hit_s, hit_c, grads) at x, as the problem gives them.
  py::tuple evaluate_at(Array x) {
    const Evaluation& e = at(vector_of(x));
    return py::make_tuple(to_array(e.h), to_matrix(e.jh), to_array(e.g), e.hit_s, e.hit_c,
                          e.grads);
  }

  py::array_t<double> curvature_at(Array x, Array weights) {
    const Vector xv = vector_of(x);
    Matrix hess = Matrix::Zero(xv.size(), xv.size());
    add_curvature(xv, vector_of(weights), hess);
    return to_matrix(hess);
  }

  // The state at the kept point, for the problem's memo: (x, h, jh, qs,
  // values, (hit_s, hit_c, grads), bounds); None without one.
  py::object kept_state() const {
    if (!kept_.valid) return py::none();
    return py::make_tuple(to_array(kept_.x), to_array(kept_.h), to_matrix(kept_.jh),
                          obstacles_ ? py::object(kept_.qs) : py::none(), kept_.values,
                          py::make_tuple(kept_.hit_s, kept_.hit_c, kept_.grads),
                          obstacles_ ? py::object(kept_.bounds) : py::none());
  }

  Eigen::Index num_equalities() const { return rows_; }
  bool obstacles() const { return obstacles_; }

 private:
  static py::array_t<double> to_array(const Vector& v) {
    return py::array_t<double>(v.size(), v.data());
  }
  static py::array_t<double> to_matrix(const Matrix& m) {
    return py::array_t<double>({m.rows(), m.cols()}, m.data());
  }

  End end_of(py::dict d) {
    End end;
    end.fixed = d["fixed"].cast<bool>();
    end.rows = d["rows"].cast<Eigen::Index>();
    if (end.fixed) {
      end.q0 = vector_of(d["q"].cast<Array>());
    } else {
      end.kinematics = d["kinematics"];
      end.code = d["code"].cast<int>();
      end.frame = d["frame"].cast<int>();
      end.target = d["target"];
      end.curvature_scale = vector_of(d["curvature_scale"].cast<Array>());
    }
    if (!d["scale"].is_none()) end.scale = vector_of(d["scale"].cast<Array>());
    return end;
  }

  void evaluate(const Vector& x) {
    const Eigen::Index nx = M_ * N_;
    if (x.size() != nx) throw std::invalid_argument("x has not the problem's size");
    Evaluation& e = latest_;
    e.valid = false;
    e.x = x;
    e.h.resize(rows_);
    e.jh = Matrix::Zero(rows_, nx);
    Eigen::Index row = 0;
    for (size_t k = 0; k < 2; ++k) {
      End& end = ends_[k];
      const Eigen::Index offset = k == 0 ? 0 : nx - N_;
      const Vector q = x.segment(offset, N_);
      if (end.fixed) {
        e.h.segment(row, end.rows) = q - end.q0;
        e.jh.block(row, offset, end.rows, N_).setIdentity();
      } else {
        py::tuple out = end.kinematics.attr("residual_and_jacobian")(end.code, end.frame,
                                                                      end.target, to_array(q));
        Array r = out[0].cast<Array>(), j = out[1].cast<Array>();
        e.h.segment(row, end.rows) = vector_of(r);
        e.jh.block(row, offset, end.rows, N_) = matrix_of(j, "jacobian");
      }
      if (end.scale.size()) {
        e.h.segment(row, end.rows).array() *= end.scale.array();
        e.jh.block(row, offset, end.rows, N_).array().colwise() *= end.scale.array();
      }
      row += end.rows;
    }
    if (obstacles_) {
      Eigen::Map<const Matrix> p(x.data(), M_, N_);
      const Matrix qs = basis_ * p;
      py::object lower;
      if (last_qs_.rows() == qs.rows() && last_qs_.cols() == qs.cols()) {
        const Matrix low = last_bounds_ - (qs - last_qs_).cwiseAbs() * lever_;
        lower = to_matrix(low);
      } else {
        lower = py::array_t<double>(std::vector<py::ssize_t>{0, 0});
      }
      e.qs = to_matrix(qs);
      py::tuple fk = placements_(e.qs, moving_).cast<py::tuple>();
      py::tuple out = barrier_(fk[0], fk[1], lower, activation_, clearance_, inactive_, c1_, c2_,
                               scale_, floor_, chain_)
                          .cast<py::tuple>();
      e.values = out[0];
      Array values = out[0].cast<Array>();
      e.g = vector_of(values);
      e.bounds = out[1].cast<Array>();
      e.hit_s = out[2].cast<IndexArray>();
      e.hit_c = out[3].cast<IndexArray>();
      e.grads = out[4].cast<Array>();
      last_qs_ = qs;
      last_bounds_ = matrix_of(e.bounds, "bounds");
    } else {
      e.g.resize(0);
      e.values = py::none();
      e.hit_s = IndexArray(0);
      e.hit_c = IndexArray(0);
      e.grads = Array(std::vector<py::ssize_t>{0, N_});
    }
    e.valid = true;
  }

  Eigen::Index M_ = 0, N_ = 0, rows_ = 0;
  std::vector<End> ends_;
  double reuse_ = 0.0, step_ = 1e-6;
  bool obstacles_ = false;
  Matrix basis_, lever_;
  py::object placements_, barrier_, moving_, clearance_, inactive_, floor_, chain_;
  double activation_ = 0.0, c1_ = 0.0, c2_ = 0.0, scale_ = 1.0;
  Matrix last_qs_, last_bounds_;
  Evaluation latest_, kept_;
};

// The augmented Lagrangian of one outer iteration: multipliers, penalty and
// the callbacks that give the constraints.
struct Augmented {
  const Objective& objective;
  Vector lam, mu;
  double penalty;
  double mu_mu;
  Matrix basis;  // (S, M): the samples' B-spline basis
  long long num_cols;
  // values(x) -> (h, g); counts one evaluation (and checks the budgets).
  py::function values;
  // derivatives(x, counted) -> (h, jh, g, hit_s, hit_c, grads, curvature).
  py::function derivatives;
  // Each sample's nonzero basis entries: columns first .. first + count - 1.
  std::vector<Eigen::Index> support_first, support_count;
  // The constraints evaluated here (then `tick()` counts each evaluation and
  // checks the budgets), or null: the callbacks give them.
  Constraints* constraints = nullptr;
  py::object tick;

  double merit(const Vector& x) const {
    if (constraints != nullptr) {
      tick();
      const Evaluation& e = constraints->at(x);
      return merit_of(x, e.h, e.g);
    }
    py::tuple out = values(py::array_t<double>(x.size(), x.data()));
    Array h_a = out[0].cast<Array>(), g_a = out[1].cast<Array>();
    return merit_of(x, vector_of(h_a), vector_of(g_a));
  }

  double merit_of(const Vector& x, const Eigen::Ref<const Vector>& h,
                  const Eigen::Ref<const Vector>& g) const {
    const double f = objective.value(x);
    double shifted = 0.0;
    for (Eigen::Index i = 0; i < g.size(); ++i) {
      const double s = std::max(0.0, mu(i) + penalty * g(i));
      shifted += s * s;
    }
    return f + lam.dot(h) + 0.5 * penalty * h.dot(h) + (shifted - mu_mu) / (2.0 * penalty);
  }

  double full(const Vector& x, bool counted, Vector& grad, Matrix& hess) const {
    // The constraints at x: the kept evaluation's (read in place), or the
    // callback's arrays.
    Array h_a, jh_a, g_a, grads_a, curvature_a;
    IndexArray hs_a, hc_a;
    const double *h_data, *jh_data, *g_data;
    Eigen::Index num_h, num_g;
    if (constraints != nullptr) {
      if (counted) tick();
      constraints->keep(x);
      const Evaluation& e = constraints->kept();
      h_data = e.h.data();
      num_h = e.h.size();
      jh_data = e.jh.data();
      g_data = e.g.data();
      num_g = e.g.size();
      hs_a = e.hit_s;
      hc_a = e.hit_c;
      grads_a = e.grads;
    } else {
      py::tuple out = derivatives(py::array_t<double>(x.size(), x.data()), counted);
      h_a = out[0].cast<Array>();
      jh_a = out[1].cast<Array>();
      g_a = out[2].cast<Array>();
      hs_a = out[3].cast<IndexArray>();
      hc_a = out[4].cast<IndexArray>();
      grads_a = out[5].cast<Array>();
      curvature_a = out[6].cast<Array>();
      h_data = h_a.data();
      num_h = h_a.size();
      jh_data = jh_a.data();
      g_data = g_a.data();
      num_g = g_a.size();
    }
    Eigen::Map<const Vector> h(h_data, num_h), g(g_data, num_g);
    const Eigen::Index nx = x.size();
    const double f = objective.value_and_gradient(x, grad);
    Vector shifted(g.size());
    for (Eigen::Index i = 0; i < g.size(); ++i) shifted(i) = std::max(0.0, mu(i) + penalty * g(i));
    const double value = f + lam.dot(h) + 0.5 * penalty * h.dot(h) +
                         (shifted.squaredNorm() - mu_mu) / (2.0 * penalty);
    hess.setZero(nx, nx);
    objective.add_hessian(x, hess);
    if (h.size()) {
      Eigen::Map<const Matrix> jh(jh_data, h.size(), nx);
      grad += jh.transpose() * (lam + penalty * h);
      // The end conditions' rows are nonzero on the end control points only.
      std::vector<Eigen::Index> used;
      for (Eigen::Index c = 0; c < nx; ++c)
        if ((jh.col(c).array() != 0.0).any()) used.push_back(c);
      for (Eigen::Index a : used)
        for (Eigen::Index b : used) hess(a, b) += penalty * jh.col(a).dot(jh.col(b));
      if (constraints != nullptr)
        constraints->add_curvature(x, lam + penalty * h, hess);
      else
        hess += matrix_of(curvature_a, "curvature");
    }
    // Obstacle rows: d g_{s,c} / d P_i = B[s, i] G_h for hit h = (s, c); a
    // sample's basis row is nonzero on `order` consecutive control points
    // only, so each active row adds a (order N)^2 block (r r^T, r = b (x) G).
    const Eigen::Index H = hs_a.size(), N = objective.num_joints();
    if (H) {
      const long long* hs = hs_a.data();
      const long long* hc = hc_a.data();
      Eigen::Map<const Matrix> G(grads_a.data(), H, N);
      Vector row;
      for (Eigen::Index k = 0; k < H; ++k) {
        const double weight = shifted(hs[k] * num_cols + hc[k]);
        if (weight == 0.0) continue;  // rmatvec adds 0 and the row is inactive
        const Eigen::Index first = support_first[hs[k]], count = support_count[hs[k]];
        row.resize(count * N);
        for (Eigen::Index i = 0; i < count; ++i)
          row.segment(i * N, N) = basis(hs[k], first + i) * G.row(k).transpose();
        grad.segment(first * N, count * N) += weight * row;
        hess.block(first * N, first * N, count * N, count * N).noalias() +=
            penalty * (row * row.transpose());
      }
    }
    return value;
  }
};

Vector clip(const Vector& v, const Vector& lo, const Vector& hi) {
  return v.cwiseMax(lo).cwiseMin(hi);
}

}  // namespace

// `_projected_newton` of augmented_lagrangian.py. Returns (x, iterations,
// converged, message).
py::tuple projected_newton(const Objective& objective, Array x0, Array lower, Array upper,
                           Array lam, Array mu, double penalty, Array basis, long long num_cols,
                           py::function values, py::function derivatives, int max_iterations,
                           double gtol, double max_step, double rtol, int window,
                           Constraints* constraints, py::object tick) {
  const Vector lo = vector_of(lower), hi = vector_of(upper);
  Vector x = vector_of(x0);
  const Eigen::Index nx = x.size();
  if (lo.size() != nx || hi.size() != nx || nx != objective.num_points() * objective.num_joints())
    throw std::invalid_argument("x, lower and upper must have the problem's size");
  Augmented al{objective, vector_of(lam), vector_of(mu), penalty, 0.0,
               matrix_of(basis, "basis"), num_cols, values, derivatives};
  al.mu_mu = al.mu.squaredNorm();
  al.constraints = constraints;
  al.tick = tick;
  for (Eigen::Index r = 0; r < al.basis.rows(); ++r) {
    Eigen::Index first = -1, last = -1;
    for (Eigen::Index i = 0; i < al.basis.cols(); ++i) {
      if (al.basis(r, i) != 0.0) {
        if (first < 0) first = i;
        last = i;
      }
    }
    al.support_first.push_back(first < 0 ? 0 : first);
    al.support_count.push_back(first < 0 ? 0 : last - first + 1);
  }
  auto result = [&](int iterations, bool converged, const char* message) {
    return py::make_tuple(py::array_t<double>(x.size(), x.data()), iterations, converged,
                          std::string(message));
  };
  double damping = 1e-8;
  double radius = max_step;
  Vector grad;
  Matrix hess;
  double value = al.full(x, true, grad, hess);
  const double scale = std::max(1.0, hess.diagonal().cwiseAbs().maxCoeff());
  std::vector<double> history{value};
  Vector candidate(nx), next_grad;
  Matrix next_hess;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    const Vector projected = clip(x - grad, lo, hi) - x;
    if (projected.cwiseAbs().maxCoeff() <= gtol)
      return result(iteration, true, "projected gradient below tolerance");
    std::vector<Eigen::Index> free;
    for (Eigen::Index i = 0; i < nx; ++i) {
      const bool at_bound = (x(i) <= lo(i) + 1e-12 && grad(i) > 0) ||
                            (x(i) >= hi(i) - 1e-12 && grad(i) < 0);
      if (!at_bound) free.push_back(i);
    }
    const Eigen::Index nf = (Eigen::Index)free.size();
    bool accepted = false, evaluated = false;
    double alpha = 1.0, longest = 0.0, next_value = 0.0;
    for (int attempt = 0; attempt < 4; ++attempt) {
      Matrix reduced(nf, nf);
      Vector rhs(nf);
      for (Eigen::Index a = 0; a < nf; ++a) {
        rhs(a) = grad(free[a]);
        for (Eigen::Index b = 0; b < nf; ++b) reduced(a, b) = hess(free[a], free[b]);
        reduced(a, a) += damping * scale;
      }
      Eigen::LLT<Matrix> factor(reduced);
      if (factor.info() != Eigen::Success) {
        damping *= 10.0;
        continue;
      }
      const Vector solution = factor.solve(rhs);
      Vector step = Vector::Zero(nx);
      for (Eigen::Index a = 0; a < nf; ++a) step(free[a]) = -solution(a);
      longest = step.cwiseAbs().maxCoeff();
      if (longest > radius) {
        step *= radius / longest;
        longest = radius;
      }
      const double predicted = -(grad.dot(step) + 0.5 * step.dot(hess * step));
      if (predicted <= 1e-8 * std::max(1.0, std::abs(value)))
        return result(iteration, true, "predicted decrease below tolerance");
      alpha = 1.0;
      for (int trial = 0; trial < 6; ++trial) {
        candidate = clip(x + alpha * step, lo, hi);
        const double decrease = grad.dot(candidate - x);
        if (decrease >= 0) {
          alpha *= 0.5;
          continue;
        }
        const double trial_value = al.merit(candidate);
        if (trial_value <= value + 1e-4 * decrease) {
          accepted = evaluated = true;
          next_value = al.full(candidate, false, next_grad, next_hess);
          break;
        }
        const double slope = decrease / alpha;
        const double excess = trial_value - value - decrease;
        const double quadratic = excess > 0 ? -slope * alpha * alpha / (2.0 * excess) : 0.5 * alpha;
        alpha = std::clamp(quadratic, 0.1 * alpha, 0.5 * alpha);
      }
      if (accepted) {
        const double taken = alpha * longest;
        radius = alpha == 1.0 ? std::min(max_step, 2.0 * taken) : std::max(taken, 1e-6);
        break;
      }
      damping *= 10.0;
    }
    if (!accepted) {
      // Fallback on a nonsmooth spot: projected steepest descent.
      double a = std::min(1.0, max_step / std::max(grad.cwiseAbs().maxCoeff(), 1e-300));
      for (int trial = 0; trial < 12; ++trial) {
        candidate = clip(x - a * grad, lo, hi);
        const double decrease = grad.dot(candidate - x);
        if (decrease < 0 && al.merit(candidate) <= value + 1e-4 * decrease) {
          accepted = true;
          break;
        }
        a *= 0.25;
      }
    }
    if (!accepted) return result(iteration, false, "line search failed");
    x = candidate;
    damping = std::max(1e-10, damping * 0.1);
    if (!evaluated) next_value = al.full(x, true, next_grad, next_hess);
    grad.swap(next_grad);
    hess.swap(next_hess);
    if (value - next_value <= 1e-8 * std::max(1.0, std::abs(value)))
      return result(iteration + 1, true, "no further decrease");
    value = next_value;
    history.push_back(value);
    const size_t w = (size_t)window;
    if (rtol > 0 && history.size() > w &&
        history[history.size() - 1 - w] - value <= rtol * std::max(1.0, std::abs(value)))
      return result(iteration + 1, true, "relative decrease below inner_rtol");
  }
  return result(max_iterations, false, "iteration limit");
}

// The objective's value and gradient, and its Hessian model (for tests).
py::tuple objective_terms(const Objective& objective, Array x) {
  const Vector xv = vector_of(x);
  Vector grad;
  const double f = objective.value_and_gradient(xv, grad);
  Matrix hess = Matrix::Zero(xv.size(), xv.size());
  objective.add_hessian(xv, hess);
  return py::make_tuple(f, grad, hess);
}

PYBIND11_MODULE(_newton, m) {
  m.doc() = "The augmented Lagrangian's inner projected Newton loop, compiled.";
  py::class_<Objective>(m, "Objective")
      .def(py::init<Array, Array, Array, Array, double, double>(), py::arg("action"),
           py::arg("joint_weights"), py::arg("basis_d1"), py::arg("quad_weights"),
           py::arg("slope_weight"), py::arg("eps"));
  py::class_<Constraints>(m, "Constraints")
      .def(py::init<py::dict>(), py::arg("spec"))
      .def("set_last_bounds", &Constraints::set_last_bounds)
      .def("last_bounds", &Constraints::last_bounds)
      .def("evaluate", &Constraints::evaluate_at)
      .def("curvature", &Constraints::curvature_at)
      .def("kept_state", &Constraints::kept_state);
  m.def("projected_newton", &projected_newton, py::arg("objective"), py::arg("x0"),
        py::arg("lower"), py::arg("upper"), py::arg("lam"), py::arg("mu"), py::arg("penalty"),
        py::arg("basis"), py::arg("num_cols"), py::arg("values"), py::arg("derivatives"),
        py::arg("max_iterations"), py::arg("gtol"), py::arg("max_step"), py::arg("rtol"),
        py::arg("window"), py::arg("constraints") = nullptr, py::arg("tick") = py::none());
  m.def("objective_terms", &objective_terms);
}
