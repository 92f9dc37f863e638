// Compiled kinematics for the planner's hot loops (see kinematics_kernel.py).
//
// From Python, one Pinocchio call costs a few microseconds of binding
// overhead around a kernel of about one: the optimiser's distance
// evaluation ran one computeJointJacobians per sample and read every moving
// joint's placement one by one, and inverse kinematics ran about 1700 Newton
// steps a plan, each about ten binding calls. This module runs the same
// Pinocchio algorithms (the pin wheel's own library, so the same code) over
// a whole batch, or a whole Newton loop, in one call:
// - `joint_placements` / `joint_placements_and_jacobians`: the placements of
//   given joints at every sample (S, M, 4, 4) and the world-frame joint
//   Jacobian data.J of every sample (S, 6, nv);
// - `residual_and_jacobian`: the end-condition residuals of varplan_pin.ends;
// - `solve_ik`: varplan_pin.kinematics.ik.solve_ik's damped least-squares loop;
// - `slide`: the iterates of varplan_pin.kinematics.ik.closest_solution's slide;
// - `jacobian_differences`: the central differences of an end Jacobian.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

// Pinocchio 4's umbrella headers (its per-class headers moved between versions).
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>
#include <pinocchio/spatial.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;
namespace pin = pinocchio;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vector = Eigen::VectorXd;

enum class EndKind { kPosition = 0, kPose = 1 };

class Kinematics {
 public:
  // `model_text`: pinocchio.Model.saveToString() of the robot's model.
  explicit Kinematics(const std::string& model_text) {
    model_.loadFromString(model_text);
    data_ = pin::Data(model_);
  }

  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  int nframes() const { return (int)model_.nframes; }

  py::array_t<double> joint_placements(Array qs, const std::vector<int>& joints) {
    return batch(qs, joints, false)[0].cast<py::array_t<double>>();
  }

  py::tuple joint_placements_and_jacobians(Array qs, const std::vector<int>& joints) {
    return batch(qs, joints, true);
  }

  // The residual and Jacobian of an end condition (`kind` 0: position
  // target (3,), 1: pose target (4, 4)), as varplan_pin.ends computes them.
  py::tuple residual_and_jacobian(int kind, int frame, Array target, Array q) {
    const EndTarget end = end_target(kind, frame, target);
    Vector r(end.rows);
    RowMatrix jac(end.rows, model_.nv);
    residual(end, vector_of(q, "q"), true, r, jac);
    return py::make_tuple(to_array(r), to_array(jac));
  }

  // The loop of varplan_pin.kinematics.ik.solve_ik, step for step (see there); `kind`
  // 0 is a position target (3,), 1 a pose target (4, 4). `stall_iterations`
  // < 0 never gives up early. Returns (q, converged, iterations).
  py::tuple solve_ik(int kind, int frame, Array target, Array q0, Array lower, Array upper,
                     double tolerance, int max_iterations, double damping,
                     int stall_iterations) {
    const EndTarget end = end_target(kind, frame, target);
    const Vector lo = vector_of(lower, "lower"), hi = vector_of(upper, "upper");
    Vector q = vector_of(q0, "q0").cwiseMax(lo).cwiseMin(hi);
    Vector r(end.rows);
    RowMatrix jac(end.rows, model_.nv);
    double best = std::numeric_limits<double>::infinity();
    int best_at = 0, iteration = 0;
    for (; iteration < max_iterations; ++iteration) {
      residual(end, q, true, r, jac);
      const double err = std::sqrt(r.dot(r));
      if (err < tolerance) return py::make_tuple(to_array(q), true, iteration);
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
    residual(end, q, false, r, jac);
    return py::make_tuple(to_array(q), r.norm() < tolerance, iteration);
  }

  // The slide of varplan_pin.kinematics.ik.closest_solution (see there): SQP steps on
  // min |q - reference|^2 s.t. h(q) = 0, capped at `max_step` per joint.
  // Returns every iterate, (K, nq).
  py::array_t<double> slide(int kind, int frame, Array target, Array q0, Array reference,
                            Array lower, Array upper, double max_step, int max_iterations) {
    const EndTarget end = end_target(kind, frame, target);
    const Vector lo = vector_of(lower, "lower"), hi = vector_of(upper, "upper");
    const Vector ref = vector_of(reference, "reference");
    Vector current = vector_of(q0, "q0");
    Vector r(end.rows);
    RowMatrix jac(end.rows, model_.nv);
    std::vector<Vector> iterates;
    for (int iteration = 0; iteration < max_iterations; ++iteration) {
      residual(end, current, true, r, jac);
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
    py::array_t<double> out({(py::ssize_t)iterates.size(), (py::ssize_t)model_.nq});
    double* data = out.mutable_data();
    for (const Vector& q : iterates) data = std::copy(q.data(), q.data() + q.size(), data);
    return out;
  }

  // Central differences of the end Jacobian: D[i] = J(q + step e_i) - J(q - step e_i)
  // (not yet divided by 2 step), (nv, rows, nv), for varplan_pin.transcription.problem's
  // curvature term (2 nv Jacobians in one call).
  py::array_t<double> jacobian_differences(int kind, int frame, Array target, Array q0,
                                           double step) {
    const EndTarget end = end_target(kind, frame, target);
    const Vector q = vector_of(q0, "q");
    const py::ssize_t n = model_.nv, m = end.rows;
    py::array_t<double> out({n, m, n});
    double* data = out.mutable_data();
    Vector r(m);
    RowMatrix plus(m, n), minus(m, n);
    for (py::ssize_t i = 0; i < n; ++i) {
      Vector shifted = q;
      shifted[i] += step;
      residual(end, shifted, true, r, plus);
      shifted = q;
      shifted[i] -= step;
      residual(end, shifted, true, r, minus);
      Eigen::Map<RowMatrix>(data + i * m * n, m, n) = plus - minus;
    }
    return out;
  }

 private:
  struct EndTarget {
    EndKind kind;
    int frame;
    int rows;
    pin::SE3 pose;
    Eigen::Vector3d point;
  };

  EndTarget end_target(int kind, int frame, const Array& target) const {
    check_frame(frame);
    if (kind == 1) return {EndKind::kPose, frame, 6, se3_of(target), Eigen::Vector3d::Zero()};
    if (kind == 0) return {EndKind::kPosition, frame, 3, pin::SE3::Identity(), point_of(target)};
    throw std::invalid_argument("kind must be 0 (position) or 1 (pose)");
  }

  void residual(const EndTarget& end, const Vector& q, bool with_jacobian, Vector& r,
                RowMatrix& jac) {
    if (end.kind == EndKind::kPose)
      pose_residual(end.frame, end.pose, q, with_jacobian, r, jac);
    else
      position_residual(end.frame, end.point, q, with_jacobian, r, jac);
  }

  // `matrix^-1 rhs` for a small symmetric positive definite matrix, as
  // varplan_pin.kinematics.ik._spd_solve (Cholesky, LU when it is not positive definite).
  static Vector spd_solve(const Eigen::MatrixXd& matrix, const Vector& rhs) {
    Eigen::LLT<Eigen::MatrixXd> llt(matrix);
    if (llt.info() == Eigen::Success) return llt.solve(rhs);
    return matrix.partialPivLu().solve(rhs);
  }

  void check_frame(int frame) const {
    if (frame < 0 || frame >= (int)model_.nframes) throw std::out_of_range("frame out of range");
  }

  Vector vector_of(const Array& values, const char* name) const {
    if (values.ndim() != 1 || values.shape(0) != model_.nq)
      throw std::invalid_argument(std::string(name) + " must have shape (nq,)");
    return Eigen::Map<const Vector>(values.data(), model_.nq);
  }

  static pin::SE3 se3_of(const Array& target) {
    if (target.ndim() != 2 || target.shape(0) != 4 || target.shape(1) != 4)
      throw std::invalid_argument("target must have shape (4, 4)");
    const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> h(target.data());
    return pin::SE3(Eigen::Matrix3d(h.topLeftCorner<3, 3>()), Eigen::Vector3d(h.topRightCorner<3, 1>()));
  }

  static Eigen::Vector3d point_of(const Array& target) {
    if (target.ndim() != 1 || target.shape(0) != 3)
      throw std::invalid_argument("target must have shape (3,)");
    return Eigen::Vector3d(target.data()[0], target.data()[1], target.data()[2]);
  }

  // log6(target^-1 oMf) and Jlog6 * J_local, as varplan_pin.ends.Pose.
  void pose_residual(int frame, const pin::SE3& target, const Vector& q, bool with_jacobian,
                     Vector& r, RowMatrix& jac) {
    if (with_jacobian)
      pin::computeJointJacobians(model_, data_, q);
    else
      pin::forwardKinematics(model_, data_, q);
    pin::updateFramePlacement(model_, data_, frame);
    const pin::SE3 error = target.actInv(data_.oMf[frame]);
    r = pin::log6(error).toVector();
    if (!with_jacobian) return;
    frame_jacobian_.setZero(6, model_.nv);
    pin::getFrameJacobian(model_, data_, frame, pin::LOCAL, frame_jacobian_);
    Eigen::Matrix<double, 6, 6> jlog;
    pin::Jlog6(error, jlog);
    jac = jlog * frame_jacobian_;
  }

  // oMf.translation - target and the LOCAL_WORLD_ALIGNED linear rows, as
  // varplan_pin.ends.Position.
  void position_residual(int frame, const Eigen::Vector3d& target, const Vector& q,
                         bool with_jacobian, Vector& r, RowMatrix& jac) {
    if (with_jacobian)
      pin::computeJointJacobians(model_, data_, q);
    else
      pin::forwardKinematics(model_, data_, q);
    pin::updateFramePlacement(model_, data_, frame);
    r = data_.oMf[frame].translation() - target;
    if (!with_jacobian) return;
    frame_jacobian_.setZero(6, model_.nv);
    pin::getFrameJacobian(model_, data_, frame, pin::LOCAL_WORLD_ALIGNED, frame_jacobian_);
    jac = frame_jacobian_.topRows<3>();
  }

  py::tuple batch(const Array& qs, const std::vector<int>& joints, bool jacobians) {
    if (qs.ndim() != 2 || qs.shape(1) != model_.nq)
      throw std::invalid_argument("qs must have shape (S, nq)");
    for (int j : joints)
      if (j < 0 || j >= (int)model_.njoints) throw std::out_of_range("joint out of range");
    const py::ssize_t count = qs.shape(0), m = (py::ssize_t)joints.size(), nv = model_.nv;
    py::array_t<double> placements({count, m, (py::ssize_t)4, (py::ssize_t)4});
    py::array_t<double> jac_out(jacobians ? std::vector<py::ssize_t>{count, 6, nv}
                                          : std::vector<py::ssize_t>{0, 6, nv});
    double* out = placements.mutable_data();
    double* jout = jac_out.mutable_data();
    for (py::ssize_t s = 0; s < count; ++s) {
      const Eigen::Map<const Vector> q(qs.data() + s * model_.nq, model_.nq);
      if (jacobians)
        pin::computeJointJacobians(model_, data_, q);
      else
        pin::forwardKinematics(model_, data_, q);
      for (py::ssize_t k = 0; k < m; ++k) {
        Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> h(out + (s * m + k) * 16);
        h = data_.oMi[joints[k]].toHomogeneousMatrix();
      }
      if (jacobians) {
        Eigen::Map<Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor>> j(jout + s * 6 * nv, 6, nv);
        j = data_.J;
      }
    }
    return py::make_tuple(placements, jac_out);
  }

  static py::array_t<double> to_array(const Vector& v) {
    py::array_t<double> out(v.size());
    std::copy(v.data(), v.data() + v.size(), out.mutable_data());
    return out;
  }

  static py::array_t<double> to_array(const RowMatrix& m) {
    py::array_t<double> out({(py::ssize_t)m.rows(), (py::ssize_t)m.cols()});
    std::copy(m.data(), m.data() + m.size(), out.mutable_data());
    return out;
  }

  pin::Model model_;
  pin::Data data_;
  pin::Data::Matrix6x frame_jacobian_;
};

PYBIND11_MODULE(_pin_kernels, m) {
  m.doc() = "Compiled kinematics for varplan_pin (see varplan_pin.kinematics.kernel).";
  // The Pinocchio headers this was compiled against; the loader refuses the
  // module when the installed Pinocchio differs (its model layout could).
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  py::class_<Kinematics>(m, "Kinematics")
      .def(py::init<const std::string&>(), py::arg("model_text"))
      .def_property_readonly("nq", &Kinematics::nq)
      .def_property_readonly("nv", &Kinematics::nv)
      .def_property_readonly("nframes", &Kinematics::nframes)
      .def("joint_placements", &Kinematics::joint_placements, py::arg("qs"), py::arg("joints"))
      .def("joint_placements_and_jacobians", &Kinematics::joint_placements_and_jacobians,
           py::arg("qs"), py::arg("joints"))
      .def("residual_and_jacobian", &Kinematics::residual_and_jacobian, py::arg("kind"),
           py::arg("frame"), py::arg("target"), py::arg("q"))
      .def("solve_ik", &Kinematics::solve_ik, py::arg("kind"), py::arg("frame"),
           py::arg("target"), py::arg("q0"), py::arg("lower"), py::arg("upper"),
           py::arg("tolerance"), py::arg("max_iterations"), py::arg("damping"),
           py::arg("stall_iterations"))
      .def("slide", &Kinematics::slide, py::arg("kind"), py::arg("frame"), py::arg("target"),
           py::arg("q0"), py::arg("reference"), py::arg("lower"), py::arg("upper"),
           py::arg("max_step"), py::arg("max_iterations"))
      .def("jacobian_differences", &Kinematics::jacobian_differences, py::arg("kind"),
           py::arg("frame"), py::arg("target"), py::arg("q"), py::arg("step"));
}
