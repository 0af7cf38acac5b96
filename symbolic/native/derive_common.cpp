#include "derive.hpp"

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

  void save(const casadi::Function & f, const std::string & out_dir)
  {
    f.save(out_dir + "/" + f.name() + ".casadi");
  }
} // namespace ospnn_derive
