// The Pinocchio side of _pin_kernels, behind an interface of Eigen types.
//
// The extension is three translation units so that setup.py can compile
// them in parallel, each with only the headers it needs: _pin_kernels.cpp
// (the pybind11 bindings, argument checks and array conversions; no
// Pinocchio header), _pin_kernels_core.cpp (the algorithms: the Pinocchio
// calls, the IK and slide loops; no pybind11, no Boost.Serialization) and
// _pin_kernels_model.cpp (Model::loadFromString: the Boost.Serialization
// instantiations, the largest share of the compile, alone).
#pragma once

#include <Eigen/Core>

#include <memory>
#include <string>
#include <vector>

namespace varplan_pin_kernels {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vector = Eigen::VectorXd;

enum class EndKind { kPosition = 0, kPose = 1 };

// An end condition, already checked: a pose target (rotation, translation)
// or a position target (point) of frame `frame`.
struct EndSpec {
  EndKind kind;
  int frame;
  int rows;
  Eigen::Matrix3d rotation;
  Eigen::Vector3d translation;
  Eigen::Vector3d point;
};

// pinocchio::Model/Data of one robot and the algorithms over them. The
// callers check every argument's shape and index (this does not).
class Core {
 public:
  // `model_text`: pinocchio.Model.saveToString() of the robot's model.
  explicit Core(const std::string& model_text);
  ~Core();
  Core(const Core&) = delete;
  Core& operator=(const Core&) = delete;

  int nq() const;
  int nv() const;
  int nframes() const;
  int njoints() const;

  // Placements (count, joints, 4, 4) row-major into `placements` and, if
  // `jacobians` is not null, data.J (count, 6, nv) row-major into it.
  void batch(const double* qs, long count, const std::vector<int>& joints, double* placements,
             double* jacobians);

  // r (end.rows) and, if `with_jacobian`, jac (end.rows, nv), sized by the caller.
  void residual(const EndSpec& end, const Vector& q, bool with_jacobian, Vector& r,
                RowMatrix& jac);

  // varplan_pin.ik.solve_ik's loop from `q` (clamped first); `q` ends as
  // the result. Returns whether it converged; `iterations` the count.
  bool solve_ik(const EndSpec& end, Vector& q, const Vector& lo, const Vector& hi,
                double tolerance, int max_iterations, double damping, int stall_iterations,
                int& iterations);

  // The iterates of varplan_pin.ik.closest_solution's slide.
  std::vector<Vector> slide(const EndSpec& end, const Vector& q0, const Vector& reference,
                            const Vector& lo, const Vector& hi, double max_step,
                            int max_iterations);

  // J(q + step e_i) - J(q - step e_i), (nv, end.rows, nv) row-major into `out`.
  void jacobian_differences(const EndSpec& end, const Vector& q, double step, double* out);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

// PINOCCHIO_VERSION of the headers this was compiled against.
const char* pinocchio_version();

}  // namespace varplan_pin_kernels
