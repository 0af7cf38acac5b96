// Pinocchio's algorithms on casadi::SX. One translation unit per algorithm group, so that the
// heavy template instantiations compile in parallel and with a lower peak memory.
#pragma once

// CasADi support must be declared before any other Pinocchio header.
#include "pinocchio/autodiff/casadi.hpp"
#include "pinocchio/multibody.hpp"

#include <string>
#include <vector>

namespace ospnn_derive
{
  using Model = pinocchio::Model;
  using ADModel = pinocchio::ModelTpl<casadi::SX>;
  using ADData = ADModel::Data;

  // One form of the model to derive the dynamics of. Both forms are ModelTpl<casadi::SX>, so
  // each algorithm is instantiated once and merely run twice.
  //   nominal:    the numeric model cast to SX (inertias and armature are constants); Functions
  //               keep their names ("M") and inputs.
  //   parametric: the same model whose inertias[j], j = 1 .. njoints-1, come from the SX vector
  //               pi (10 dynamic parameters per body, Pinocchio's order) and whose armature is
  //               pi's last nv entries; Functions are named with the suffix "_p" ("M_p") and
  //               take pi as their last input.
  struct Variant
  {
    ADModel model;
    std::string suffix;
    std::vector<casadi::SX> extra_inputs;
    std::vector<std::string> extra_names;
  };
  Variant nominal_variant(const Model & model);
  Variant parametric_variant(const Model & model);
  // Number of dynamic parameters of a model: 10 per body, then the armature (nv).
  int n_dynamic_parameters(const Model & model);

  // Each writes <out_dir>/<name><suffix>.casadi for the Functions it produces.
  void derive_inertia(const Variant & v, const std::string & out_dir);      // M
  void derive_coriolis(const Variant & v, const std::string & out_dir);     // C
  void derive_gravity_rnea(const Variant & v, const std::string & out_dir); // g, rnea
  void derive_aba(const Variant & v, const std::string & out_dir);          // aba
  // Kinematics do not depend on the dynamic parameters: derived from the nominal form only.
  void derive_kinematics(
    const ADModel & model, pinocchio::FrameIndex frame, const std::string & out_dir); // fk, J, Jdot

  // A symbolic column vector and its Eigen view, for feeding Pinocchio's algorithms.
  casadi::SX sym_vector(const std::string & name, int n);
  Eigen::Matrix<casadi::SX, Eigen::Dynamic, 1> as_eigen(const casadi::SX & v);
  // Dense SX matrix from an Eigen matrix of SX scalars.
  template<typename Derived>
  casadi::SX as_sx(const Eigen::MatrixBase<Derived> & m)
  {
    casadi::SX out(m.rows(), m.cols());
    pinocchio::casadi::copy(m, out);
    return out;
  }
  // The Function <name><suffix>(inputs..., extra inputs...) -> outputs of a variant.
  casadi::Function make_function(
    const Variant & v,
    const std::string & name,
    std::vector<casadi::SX> inputs,
    std::vector<std::string> input_names,
    const std::vector<casadi::SX> & outputs,
    const std::vector<std::string> & output_names);
  void save(const casadi::Function & f, const std::string & out_dir);
} // namespace ospnn_derive
