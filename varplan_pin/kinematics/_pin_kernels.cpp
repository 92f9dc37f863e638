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

// The Pinocchio side is in _pin_kernels_core.cpp and _pin_kernels_model.cpp
// (three units compiled in parallel; see _pin_kernels_core.hpp).
#include "_pin_kernels_core.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;
namespace vk = varplan_pin_kernels;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
using vk::EndKind;
using vk::EndSpec;
using vk::RowMatrix;
using vk::Vector;

class Kinematics {
 public:
  // `model_text`: pinocchio.Model.saveToString() of the robot's model.
  explicit Kinematics(const std::string& model_text) : core_(model_text) {}

  int nq() const { return core_.nq(); }
  int nv() const { return core_.nv(); }
  int nframes() const { return core_.nframes(); }

  py::array_t<double> joint_placements(Array qs, const std::vector<int>& joints) {
    return batch(qs, joints, false)[0].cast<py::array_t<double>>();
  }

  py::tuple joint_placements_and_jacobians(Array qs, const std::vector<int>& joints) {
    return batch(qs, joints, true);
  }

  // The residual and Jacobian of an end condition (`kind` 0: position
  // target (3,), 1: pose target (4, 4)), as varplan_pin.ends computes them.
  py::tuple residual_and_jacobian(int kind, int frame, Array target, Array q) {
    const EndSpec end = end_target(kind, frame, target);
    Vector r(end.rows);
    RowMatrix jac(end.rows, core_.nv());
    core_.residual(end, vector_of(q, "q"), true, r, jac);
    return py::make_tuple(to_array(r), to_array(jac));
  }

  // The loop of varplan_pin.ik.solve_ik, step for step (see there); `kind`
  // 0 is a position target (3,), 1 a pose target (4, 4). `stall_iterations`
  // < 0 never gives up early. Returns (q, converged, iterations).
  py::tuple solve_ik(int kind, int frame, Array target, Array q0, Array lower, Array upper,
                     double tolerance, int max_iterations, double damping,
                     int stall_iterations) {
    const EndSpec end = end_target(kind, frame, target);
    const Vector lo = vector_of(lower, "lower"), hi = vector_of(upper, "upper");
    Vector q = vector_of(q0, "q0");
    int iterations = 0;
    const bool converged = core_.solve_ik(end, q, lo, hi, tolerance, max_iterations, damping,
                                          stall_iterations, iterations);
    return py::make_tuple(to_array(q), converged, iterations);
  }

  // `solve_ik` from each row of `starts` (K, nq), one after the other.
  // Returns (solutions (K, nq), converged (K,)).
  py::tuple solve_ik_many(int kind, int frame, Array target, Array starts, Array lower,
                          Array upper, double tolerance, int max_iterations, double damping,
                          int stall_iterations) {
    const EndSpec end = end_target(kind, frame, target);
    const Vector lo = vector_of(lower, "lower"), hi = vector_of(upper, "upper");
    if (starts.ndim() != 2 || starts.shape(1) != core_.nq())
      throw std::invalid_argument("starts must have shape (K, nq)");
    const py::ssize_t count = starts.shape(0), nq = core_.nq();
    py::array_t<double> out({count, nq});
    py::array_t<bool> converged(count);
    const double* in = starts.data();
    double* data = out.mutable_data();
    bool* ok = converged.mutable_data();
    for (py::ssize_t k = 0; k < count; ++k) {
      Vector q = Eigen::Map<const Vector>(in + k * nq, nq);
      int iterations = 0;
      ok[k] = core_.solve_ik(end, q, lo, hi, tolerance, max_iterations, damping,
                             stall_iterations, iterations);
      std::copy(q.data(), q.data() + nq, data + k * nq);
    }
    return py::make_tuple(out, converged);
  }

  // The slide of varplan_pin.ik.closest_solution (see there): SQP steps on
  // min |q - reference|^2 s.t. h(q) = 0, capped at `max_step` per joint.
  // Returns every iterate, (K, nq).
  py::array_t<double> slide(int kind, int frame, Array target, Array q0, Array reference,
                            Array lower, Array upper, double max_step, int max_iterations) {
    const EndSpec end = end_target(kind, frame, target);
    const Vector lo = vector_of(lower, "lower"), hi = vector_of(upper, "upper");
    const Vector ref = vector_of(reference, "reference");
    const Vector current = vector_of(q0, "q0");
    const std::vector<Vector> iterates =
        core_.slide(end, current, ref, lo, hi, max_step, max_iterations);
    py::array_t<double> out({(py::ssize_t)iterates.size(), (py::ssize_t)core_.nq()});
    double* data = out.mutable_data();
    for (const Vector& q : iterates) data = std::copy(q.data(), q.data() + q.size(), data);
    return out;
  }

  // Central differences of the end Jacobian: D[i] = J(q + step e_i) - J(q - step e_i)
  // (not yet divided by 2 step), (nv, rows, nv), for varplan_pin.problem's
  // curvature term (2 nv Jacobians in one call).
  py::array_t<double> jacobian_differences(int kind, int frame, Array target, Array q0,
                                           double step) {
    const EndSpec end = end_target(kind, frame, target);
    const Vector q = vector_of(q0, "q");
    const py::ssize_t n = core_.nv(), m = end.rows;
    py::array_t<double> out({n, m, n});
    core_.jacobian_differences(end, q, step, out.mutable_data());
    return out;
  }

 private:
  EndSpec end_target(int kind, int frame, const Array& target) const {
    check_frame(frame);
    if (kind == 1) {
      if (target.ndim() != 2 || target.shape(0) != 4 || target.shape(1) != 4)
        throw std::invalid_argument("target must have shape (4, 4)");
      const Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> h(target.data());
      return {EndKind::kPose, frame, 6, Eigen::Matrix3d(h.topLeftCorner<3, 3>()),
              Eigen::Vector3d(h.topRightCorner<3, 1>()), Eigen::Vector3d::Zero()};
    }
    if (kind == 0) {
      if (target.ndim() != 1 || target.shape(0) != 3)
        throw std::invalid_argument("target must have shape (3,)");
      return {EndKind::kPosition, frame, 3, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(),
              Eigen::Vector3d(target.data()[0], target.data()[1], target.data()[2])};
    }
    throw std::invalid_argument("kind must be 0 (position) or 1 (pose)");
  }

  void check_frame(int frame) const {
    if (frame < 0 || frame >= core_.nframes()) throw std::out_of_range("frame out of range");
  }

  Vector vector_of(const Array& values, const char* name) const {
    if (values.ndim() != 1 || values.shape(0) != core_.nq())
      throw std::invalid_argument(std::string(name) + " must have shape (nq,)");
    return Eigen::Map<const Vector>(values.data(), core_.nq());
  }

  py::tuple batch(const Array& qs, const std::vector<int>& joints, bool jacobians) {
    if (qs.ndim() != 2 || qs.shape(1) != core_.nq())
      throw std::invalid_argument("qs must have shape (S, nq)");
    for (int j : joints)
      if (j < 0 || j >= core_.njoints()) throw std::out_of_range("joint out of range");
    const py::ssize_t count = qs.shape(0), m = (py::ssize_t)joints.size(), nv = core_.nv();
    py::array_t<double> placements({count, m, (py::ssize_t)4, (py::ssize_t)4});
    py::array_t<double> jac_out(jacobians ? std::vector<py::ssize_t>{count, 6, nv}
                                          : std::vector<py::ssize_t>{0, 6, nv});
    core_.batch(qs.data(), (long)count, joints, placements.mutable_data(),
                jacobians ? jac_out.mutable_data() : nullptr);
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

  vk::Core core_;
};

PYBIND11_MODULE(_pin_kernels, m) {
  m.doc() = "Compiled kinematics for varplan_pin (see varplan_pin.kinematics.kernel).";
  // The Pinocchio headers this was compiled against; the loader refuses the
  // module when the installed Pinocchio differs (its model layout could).
  m.attr("PINOCCHIO_VERSION") = vk::pinocchio_version();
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
      .def("solve_ik_many", &Kinematics::solve_ik_many, py::arg("kind"), py::arg("frame"),
           py::arg("target"), py::arg("starts"), py::arg("lower"), py::arg("upper"),
           py::arg("tolerance"), py::arg("max_iterations"), py::arg("damping"),
           py::arg("stall_iterations"))
      .def("slide", &Kinematics::slide, py::arg("kind"), py::arg("frame"), py::arg("target"),
           py::arg("q0"), py::arg("reference"), py::arg("lower"), py::arg("upper"),
           py::arg("max_step"), py::arg("max_iterations"))
      .def("jacobian_differences", &Kinematics::jacobian_differences, py::arg("kind"),
           py::arg("frame"), py::arg("target"), py::arg("q"), py::arg("step"));
}
