#include "derive.hpp"
#include "pinocchio/algorithm/crba.hpp"

namespace ospnn_derive
{
  void derive_inertia(const Variant & v, const std::string & out_dir)
  {
    ADData ad_data(v.model);
    casadi::SX q = sym_vector("q", v.model.nq);
    pinocchio::crba(v.model, ad_data, as_eigen(q));
    // crba fills the upper triangle only.
    ad_data.M.triangularView<Eigen::StrictlyLower>() =
      ad_data.M.transpose().triangularView<Eigen::StrictlyLower>();
    save(make_function(v, "M", {q}, {"q"}, {as_sx(ad_data.M)}, {"M"}), out_dir);
  }
} // namespace ospnn_derive
