#include "derive.hpp"

#include <limits>

namespace ospnn_derive
{
  casadi::SX sym_vector(const std::string & name, int n)
  {
    return casadi::SX::sym(name, n);
  }

  Eigen::Matrix<casadi::SX, Eigen::Dynamic, 1> as_eigen(const casadi::SX & v)
  {
    Eigen::Matrix<casadi::SX, Eigen::Dynamic, 1> out(v.size1());
    for (casadi_int i = 0; i < v.size1(); ++i)
      out[i] = v(i);
    return out;
  }

  int n_dynamic_parameters(const Model & model)
  {
    return 10 * (model.njoints - 1) + model.nv;
  }

  Variant nominal_variant(const Model & model)
  {
    return Variant{model.cast<casadi::SX>(), "", {}, {}};
  }

  namespace
  {
    // pinocchio::InertiaTpl::FromDynamicParameters, except that the centre of mass is
    // c = (m c) / (m + DBL_MIN): the same double as (m c) / m for any |m| > 1e-290 kg, and
    // c = 0 rather than 0/0 = NaN in every expression for a massless body (the published
    // PUMA 560 link 1 is one: only its moment about the joint axis is given). A branch
    // (if_else) would do as well, but CasADi pushes it into every product of c: aba grew by
    // about 300 instructions (14 %).
    pinocchio::InertiaTpl<casadi::SX>
    inertia_from_dynamic_parameters(const Eigen::Matrix<casadi::SX, 10, 1> & p)
    {
      using Inertia = pinocchio::InertiaTpl<casadi::SX>;
      const casadi::SX & mass = p[0];
      const casadi::SX safe_mass = mass + std::numeric_limits<double>::min();
      Inertia::Vector3 lever;
      for (int k = 0; k < 3; ++k)
        lever[k] = p[1 + k] / safe_mass;
      const Inertia::Symmetric3::Vector6 about_origin = p.segment<6>(4);
      return Inertia(
        mass, lever,
        Inertia::Symmetric3(about_origin) + Inertia::Symmetric3::AlphaSkewSquare(mass, lever));
    }
  } // namespace

  Variant parametric_variant(const Model & model)
  {
    Variant v{model.cast<casadi::SX>(), "_p", {}, {"pi"}};
    const casadi::SX pi = sym_vector("pi", n_dynamic_parameters(model));
    const Eigen::Matrix<casadi::SX, Eigen::Dynamic, 1> p = as_eigen(pi);
    for (int j = 1; j < model.njoints; ++j)
      v.model.inertias[static_cast<std::size_t>(j)] =
        inertia_from_dynamic_parameters(p.segment<10>(10 * (j - 1)));
    v.model.armature = p.tail(model.nv);
    v.extra_inputs.push_back(pi);
    return v;
  }

  casadi::Function make_function(
    const Variant & v,
    const std::string & name,
    std::vector<casadi::SX> inputs,
    std::vector<std::string> input_names,
    const std::vector<casadi::SX> & outputs,
    const std::vector<std::string> & output_names)
  {
    inputs.insert(inputs.end(), v.extra_inputs.begin(), v.extra_inputs.end());
    input_names.insert(input_names.end(), v.extra_names.begin(), v.extra_names.end());
    return casadi::Function(name + v.suffix, inputs, outputs, input_names, output_names);
  }

  void save(const casadi::Function & f, const std::string & out_dir)
  {
    f.save(out_dir + "/" + f.name() + ".casadi");
  }
} // namespace ospnn_derive
