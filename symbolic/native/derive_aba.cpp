#include "derive.hpp"
#include "pinocchio/algorithm/aba.hpp"

namespace ospnn_derive
{
  void derive_aba(const Model & model, const std::string & out_dir)
  {
    ADModel ad_model = model.cast<casadi::SX>();
    ADData ad_data(ad_model);
    casadi::SX q = sym_vector("q", model.nq);
    casadi::SX dq = sym_vector("dq", model.nv);
    casadi::SX tau = sym_vector("tau", model.nv);
    pinocchio::aba(ad_model, ad_data, as_eigen(q), as_eigen(dq), as_eigen(tau));
    save(
      casadi::Function("aba", {q, dq, tau}, {as_sx(ad_data.ddq)}, {"q", "dq", "tau"}, {"ddq"}),
      out_dir);
  }
} // namespace ospnn_derive
