// The Pinocchio algorithms of _pin_kernels (see _pin_kernels.cpp for the
// module and _pin_kernels_core.hpp for the split).
#include "_pin_kernels_core.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>

namespace pin = pinocchio;

namespace varplan_pin_kernels {

// In _pin_kernels_model.cpp (the only unit with Boost.Serialization).
void load_model(pin::Model& model, const std::string& model_text);

const char* pinocchio_version() { return PINOCCHIO_VERSION; }

namespace {

struct Target {
  EndKind kind;
  int frame;
  int rows;
  pin::SE3 pose;
  Eigen::Vector3d point;
};

Target target_of(const EndSpec& end) {
  if (end.kind == EndKind::kPose)
    return {EndKind::kPose, end.frame, 6, pin::SE3(end.rotation, end.translation),
            Eigen::Vector3d::Zero()};
  return {EndKind::kPosition, end.frame, 3, pin::SE3::Identity(), end.point};
}

// `matrix^-1 rhs` for a small symmetric positive definite matrix, as
// varplan_pin.ik._spd_solve (Cholesky, LU when it is not positive definite).
Vector spd_solve(const Eigen::MatrixXd& matrix, const Vector& rhs) {
  Eigen::LLT<Eigen::MatrixXd> llt(matrix);
  if (llt.info() == Eigen::Success) return llt.solve(rhs);
  return matrix.partialPivLu().solve(rhs);
}

}  // namespace

struct Core::State {
  pin::Model model;
  pin::Data data;
  pin::Data::Matrix6x frame_jacobian;

  void residual(const Target& end, const Vector& q, bool with_jacobian, Vector& r,
                RowMatrix& jac) {
    if (end.kind == EndKind::kPose)
      pose_residual(end.frame, end.pose, q, with_jacobian, r, jac);
    else
      position_residual(end.frame, end.point, q, with_jacobian, r, jac);
  }

  // log6(target^-1 oMf) and Jlog6 * J_local, as varplan_pin.ends.Pose.
  void pose_residual(int frame, const pin::SE3& target, const Vector& q, bool with_jacobian,
                     Vector& r, RowMatrix& jac) {
    if (with_jacobian)
      pin::computeJointJacobians(model, data, q);
    else
      pin::forwardKinematics(model, data, q);
    pin::updateFramePlacement(model, data, frame);
    const pin::SE3 error = target.actInv(data.oMf[frame]);
    r = pin::log6(error).toVector();
    if (!with_jacobian) return;
    frame_jacobian.setZero(6, model.nv);
    pin::getFrameJacobian(model, data, frame, pin::LOCAL, frame_jacobian);
    Eigen::Matrix<double, 6, 6> jlog;
    pin::Jlog6(error, jlog);
    jac = jlog * frame_jacobian;
  }

  // oMf.translation - target and the LOCAL_WORLD_ALIGNED linear rows, as
  // varplan_pin.ends.Position.
  void position_residual(int frame, const Eigen::Vector3d& target, const Vector& q,
                         bool with_jacobian, Vector& r, RowMatrix& jac) {
    if (with_jacobian)
      pin::computeJointJacobians(model, data, q);
    else
      pin::forwardKinematics(model, data, q);
    pin::updateFramePlacement(model, data, frame);
    r = data.oMf[frame].translation() - target;
    if (!with_jacobian) return;
    frame_jacobian.setZero(6, model.nv);
    pin::getFrameJacobian(model, data, frame, pin::LOCAL_WORLD_ALIGNED, frame_jacobian);
    jac = frame_jacobian.topRows<3>();
  }
};

Core::Core(const std::string& model_text) : state_(new State) {
  load_model(state_->model, model_text);
  state_->data = pin::Data(state_->model);
}

Core::~Core() = default;

int Core::nq() const { return state_->model.nq; }
int Core::nv() const { return state_->model.nv; }
int Core::nframes() const { return (int)state_->model.nframes; }
int Core::njoints() const { return (int)state_->model.njoints; }

void Core::batch(const double* qs, long count, const std::vector<int>& joints, double* out,
                 double* jout) {
  const pin::Model& model = state_->model;
  pin::Data& data = state_->data;
  const long m = (long)joints.size(), nv = model.nv;
  const bool jacobians = jout != nullptr;
  for (long s = 0; s < count; ++s) {
    const Eigen::Map<const Vector> q(qs + s * model.nq, model.nq);
    if (jacobians)
      pin::computeJointJacobians(model, data, q);
    else
      pin::forwardKinematics(model, data, q);
    for (long k = 0; k < m; ++k) {
      Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> h(out + (s * m + k) * 16);
      h = data.oMi[joints[k]].toHomogeneousMatrix();
    }
    if (jacobians) {
      Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>> j(jout + s * 6 * nv, 6, nv);
      j = data.J;
    }
  }
}

void Core::residual(const EndSpec& end, const Vector& q, bool with_jacobian, Vector& r,
                    RowMatrix& jac) {
  state_->residual(target_of(end), q, with_jacobian, r, jac);
}

bool Core::solve_ik(const EndSpec& spec, Vector& q, const Vector& lo, const Vector& hi,
                    double tolerance, int max_iterations, double damping, int stall_iterations,
                    int& iterations) {
  const Target end = target_of(spec);
  q = q.cwiseMax(lo).cwiseMin(hi);
  Vector r(end.rows);
  RowMatrix jac(end.rows, state_->model.nv);
  double best = std::numeric_limits<double>::infinity();
  int best_at = 0, iteration = 0;
  for (; iteration < max_iterations; ++iteration) {
    state_->residual(end, q, true, r, jac);
    const double err = std::sqrt(r.dot(r));
    if (err < tolerance) {
      iterations = iteration;
      return true;
    }
    if (err < 0.9 * best) {
      best = err;
      best_at = iteration;
    } else if (stall_iterations >= 0 && iteration - best_at >= stall_iterations) {
      break;
    }
    Eigen::MatrixXd gram = jac * jac.transpose();
    gram.diagonal().array() += damping + 1e-3 * err * err;
    Vector step = jac.transpose() * spd_solve(gram, r);
    const double norm = std::sqrt(step.dot(step));
    if (norm > 0.5) step *= 0.5 / norm;
    q = (q - step).cwiseMax(lo).cwiseMin(hi);
  }
  state_->residual(end, q, false, r, jac);
  iterations = iteration;
  return r.norm() < tolerance;
}

std::vector<Vector> Core::slide(const EndSpec& spec, const Vector& q0, const Vector& ref,
                                const Vector& lo, const Vector& hi, double max_step,
                                int max_iterations) {
  const Target end = target_of(spec);
  Vector current = q0;
  Vector r(end.rows);
  RowMatrix jac(end.rows, state_->model.nv);
  std::vector<Vector> iterates;
  for (int iteration = 0; iteration < max_iterations; ++iteration) {
    state_->residual(end, current, true, r, jac);
    const Vector e = current - ref;
    Eigen::MatrixXd gram = jac * jac.transpose();
    gram.diagonal().array() += 1e-9;
    const Vector rhs = jac * e - r;
    Vector step = -e + jac.transpose() * spd_solve(gram, rhs);
    const double biggest = step.cwiseAbs().maxCoeff();
    if (biggest > max_step) step *= max_step / biggest;
    current = (current + step).cwiseMax(lo).cwiseMin(hi);
    iterates.push_back(current);
    if (biggest < 1e-6) break;
  }
  return iterates;
}

void Core::jacobian_differences(const EndSpec& spec, const Vector& q, double step, double* out) {
  const Target end = target_of(spec);
  const long n = state_->model.nv, m = end.rows;
  Vector r(m);
  RowMatrix plus(m, n), minus(m, n);
  for (long i = 0; i < n; ++i) {
    Vector shifted = q;
    shifted[i] += step;
    state_->residual(end, shifted, true, r, plus);
    shifted = q;
    shifted[i] -= step;
    state_->residual(end, shifted, true, r, minus);
    Eigen::Map<RowMatrix>(out + i * m * n, m, n) = plus - minus;
  }
}

}  // namespace varplan_pin_kernels
