#include "derive.hpp"
#include "pinocchio/algorithm/rnea.hpp"

namespace ospnn_derive
{
  void derive_gravity_rnea(const Variant & v, const std::string & out_dir)
  {
    ADData ad_data(v.model);
    casadi::SX q = sym_vector("q", v.model.nq);
    casadi::SX dq = sym_vector("dq", v.model.nv);
    casadi::SX ddq = sym_vector("ddq", v.model.nv);

    pinocchio::computeGeneralizedGravity(v.model, ad_data, as_eigen(q));
    save(make_function(v, "g", {q}, {"q"}, {as_sx(ad_data.g)}, {"g"}), out_dir);

    pinocchio::rnea(v.model, ad_data, as_eigen(q), as_eigen(dq), as_eigen(ddq));
    save(
      make_function(v, "rnea", {q, dq, ddq}, {"q", "dq", "ddq"}, {as_sx(ad_data.tau)}, {"tau"}),
      out_dir);
  }
} // namespace ospnn_derive
