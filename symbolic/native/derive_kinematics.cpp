#include "derive.hpp"
#include "pinocchio/algorithm/frames.hpp"
#include "pinocchio/algorithm/jacobian.hpp"
#include "pinocchio/algorithm/kinematics.hpp"

namespace ospnn_derive
{
  void derive_kinematics(
    const ADModel & ad_model, pinocchio::FrameIndex frame, const std::string & out_dir)
  {
    ADData ad_data(ad_model);
    casadi::SX q = sym_vector("q", ad_model.nq);
    casadi::SX dq = sym_vector("dq", ad_model.nv);
    const auto rf = pinocchio::LOCAL_WORLD_ALIGNED;

    pinocchio::forwardKinematics(ad_model, ad_data, as_eigen(q));
    pinocchio::updateFramePlacements(ad_model, ad_data);
    save(
      casadi::Function(
        "fk", {q}, {as_sx(ad_data.oMf[frame].toHomogeneousMatrix())}, {"q"}, {"pose"}),
      out_dir);

    ADData::Matrix6x J(6, ad_model.nv);
    J.setZero();
    pinocchio::computeJointJacobians(ad_model, ad_data, as_eigen(q));
    pinocchio::updateFramePlacements(ad_model, ad_data);
    pinocchio::getFrameJacobian(ad_model, ad_data, frame, rf, J);
    save(casadi::Function("J", {q}, {as_sx(J)}, {"q"}, {"J"}), out_dir);

    ADData::Matrix6x dJ(6, ad_model.nv);
    dJ.setZero();
    pinocchio::computeJointJacobiansTimeVariation(ad_model, ad_data, as_eigen(q), as_eigen(dq));
    pinocchio::updateFramePlacements(ad_model, ad_data);
    pinocchio::getFrameJacobianTimeVariation(ad_model, ad_data, frame, rf, dJ);
    save(casadi::Function("Jdot", {q, dq}, {as_sx(dJ)}, {"q", "dq"}, {"Jdot"}), out_dir);
  }
} // namespace ospnn_derive
