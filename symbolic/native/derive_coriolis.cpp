#include "derive.hpp"
#include "pinocchio/algorithm/rnea.hpp"

namespace ospnn_derive
{
  void derive_coriolis(const Model & model, const std::string & out_dir)
  {
    ADModel ad_model = model.cast<casadi::SX>();
    ADData ad_data(ad_model);
    casadi::SX q = sym_vector("q", model.nq);
    casadi::SX dq = sym_vector("dq", model.nv);
    pinocchio::computeCoriolisMatrix(ad_model, ad_data, as_eigen(q), as_eigen(dq));
    save(casadi::Function("C", {q, dq}, {as_sx(ad_data.C)}, {"q", "dq"}, {"C"}), out_dir);
  }
} // namespace ospnn_derive
