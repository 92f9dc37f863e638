// Model::loadFromString for _pin_kernels (see _pin_kernels_core.hpp). The
// Boost.Serialization of a Pinocchio model is header-only (not in
// libpinocchio_default) and its template instantiations are the largest
// share of the extension's compile: a unit of their own, compiled in
// parallel with the others.
#include <pinocchio/serialization.hpp>

#include <string>

namespace varplan_pin_kernels {

void load_model(pinocchio::Model& model, const std::string& model_text) {
  model.loadFromString(model_text);
}

}  // namespace varplan_pin_kernels
