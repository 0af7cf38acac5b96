#include "derive.hpp"
#include "pinocchio/algorithm/aba.hpp"

namespace ospnn_derive
{
  void derive_aba(const Variant & v, const std::string & out_dir)
  {
    ADData ad_data(v.model);
    casadi::SX q = sym_vector("q", v.model.nq);
    casadi::SX dq = sym_vector("dq", v.model.nv);
    casadi::SX tau = sym_vector("tau", v.model.nv);
    pinocchio::aba(v.model, ad_data, as_eigen(q), as_eigen(dq), as_eigen(tau));
    save(
      make_function(v, "aba", {q, dq, tau}, {"q", "dq", "tau"}, {as_sx(ad_data.ddq)}, {"ddq"}),
      out_dir);
  }
} // namespace ospnn_derive
