// Pinocchio's algorithms on casadi::SX. One translation unit per algorithm group, so that the
// heavy template instantiations compile in parallel and with a lower peak memory.
#pragma once

// CasADi support must be declared before any other Pinocchio header.
#include "pinocchio/autodiff/casadi.hpp"
#include "pinocchio/multibody.hpp"

#include <string>

namespace ospnn_derive
{
  using Model = pinocchio::Model;
  using ADModel = pinocchio::ModelTpl<casadi::SX>;
  using ADData = ADModel::Data;

  // Each writes <out_dir>/<name>.casadi for the Functions it produces.
  void derive_inertia(const Model & model, const std::string & out_dir);      // M
  void derive_coriolis(const Model & model, const std::string & out_dir);     // C
  void derive_gravity_rnea(const Model & model, const std::string & out_dir); // g, rnea
  void derive_aba(const Model & model, const std::string & out_dir);          // aba
  void derive_kinematics(
    const Model & model, pinocchio::FrameIndex frame, const std::string & out_dir); // fk, J, Jdot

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
  void save(const casadi::Function & f, const std::string & out_dir);
} // namespace ospnn_derive
