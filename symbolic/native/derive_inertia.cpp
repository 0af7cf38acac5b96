#include "derive.hpp"
#include "pinocchio/algorithm/crba.hpp"

namespace ospnn_derive
{
  void derive_inertia(const Model & model, const std::string & out_dir)
  {
    ADModel ad_model = model.cast<casadi::SX>();
    ADData ad_data(ad_model);
    casadi::SX q = sym_vector("q", model.nq);
    pinocchio::crba(ad_model, ad_data, as_eigen(q));
    // crba fills the upper triangle only.
    ad_data.M.triangularView<Eigen::StrictlyLower>() =
      ad_data.M.transpose().triangularView<Eigen::StrictlyLower>();
    save(casadi::Function("M", {q}, {as_sx(ad_data.M)}, {"q"}, {"M"}), out_dir);
  }
} // namespace ospnn_derive
