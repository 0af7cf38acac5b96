#include "derive.hpp"
#include "pinocchio/algorithm/rnea.hpp"

namespace ospnn_derive
{
  void derive_gravity_rnea(const Model & model, const std::string & out_dir)
  {
    ADModel ad_model = model.cast<casadi::SX>();
    ADData ad_data(ad_model);
    casadi::SX q = sym_vector("q", model.nq);
    casadi::SX dq = sym_vector("dq", model.nv);
    casadi::SX ddq = sym_vector("ddq", model.nv);

    pinocchio::computeGeneralizedGravity(ad_model, ad_data, as_eigen(q));
    save(casadi::Function("g", {q}, {as_sx(ad_data.g)}, {"q"}, {"g"}), out_dir);

    pinocchio::rnea(ad_model, ad_data, as_eigen(q), as_eigen(dq), as_eigen(ddq));
    save(
      casadi::Function(
        "rnea", {q, dq, ddq}, {as_sx(ad_data.tau)}, {"q", "dq", "ddq"}, {"tau"}),
      out_dir);
  }
} // namespace ospnn_derive
