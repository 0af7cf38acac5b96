#include "derive.hpp"
#include "pinocchio/algorithm/rnea.hpp"

namespace ospnn_derive
{
  void derive_coriolis(const Variant & v, const std::string & out_dir)
  {
    ADData ad_data(v.model);
    casadi::SX q = sym_vector("q", v.model.nq);
    casadi::SX dq = sym_vector("dq", v.model.nv);
    pinocchio::computeCoriolisMatrix(v.model, ad_data, as_eigen(q), as_eigen(dq));
    save(make_function(v, "C", {q, dq}, {"q", "dq"}, {as_sx(ad_data.C)}, {"C"}), out_dir);
  }
} // namespace ospnn_derive
