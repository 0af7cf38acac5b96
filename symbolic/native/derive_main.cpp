// ospnn-derive: load a URDF, set the drive armature, cast the model to casadi::SX and write
// Pinocchio's algorithms as serialized CasADi Functions: M, C, g, rnea, aba with the model's
// inertias and armature as constants, M_p, C_p, g_p, rnea_p, aba_p with them as the last input
// pi (10 dynamic parameters per body, then the nv armatures), and fk, J, Jdot.
//
//   ospnn-derive --urdf FILE --frame NAME --armature a1,...,anv [--lock j1=v1,...] --out DIR
//
// --lock: joints locked at the given positions (rad or m) with pinocchio::buildReducedModel
// before anything else (so --armature has one value per remaining joint).
//   ospnn-derive --version
//
// Exit status 0 on success, 2 on bad arguments or input; the message goes to stderr.
#include "derive.hpp"
#include "pinocchio/algorithm/joint-configuration.hpp"
#include "pinocchio/algorithm/model.hpp"
#include "pinocchio/parsers/urdf.hpp"

#include <cstdlib>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace
{
  std::vector<double> parse_list(const std::string & text)
  {
    std::vector<double> values;
    std::stringstream stream(text);
    std::string item;
    while (std::getline(stream, item, ','))
    {
      std::size_t used = 0;
      values.push_back(std::stod(item, &used));
      if (used != item.size())
        throw std::invalid_argument("not a number: '" + item + "'");
    }
    return values;
  }

  // "name=value,name=value" -> pairs; an empty text gives none.
  std::vector<std::pair<std::string, double>> parse_locks(const std::string & text)
  {
    std::vector<std::pair<std::string, double>> locks;
    std::stringstream stream(text);
    std::string item;
    while (std::getline(stream, item, ','))
    {
      const std::size_t eq = item.find('=');
      if (eq == std::string::npos || eq == 0)
        throw std::invalid_argument("--lock item '" + item + "' is not name=value");
      std::size_t used = 0;
      const std::string number = item.substr(eq + 1);
      const double value = std::stod(number, &used);
      if (used != number.size())
        throw std::invalid_argument("not a number: '" + number + "'");
      locks.emplace_back(item.substr(0, eq), value);
    }
    return locks;
  }
} // namespace

int main(int argc, char ** argv)
{
  std::string urdf, frame, armature, lock, out;
  for (int i = 1; i < argc; ++i)
  {
    const std::string arg = argv[i];
    if (arg == "--version")
    {
      std::cout << "pinocchio " << PINOCCHIO_VERSION << "\ncasadi "
                << casadi::CasadiMeta::version() << "\n";
      return 0;
    }
    if (i + 1 >= argc)
    {
      std::cerr << "ospnn-derive: " << arg << " needs a value\n";
      return 2;
    }
    const std::string value = argv[++i];
    if (arg == "--urdf")
      urdf = value;
    else if (arg == "--frame")
      frame = value;
    else if (arg == "--armature")
      armature = value;
    else if (arg == "--lock")
      lock = value;
    else if (arg == "--out")
      out = value;
    else
    {
      std::cerr << "ospnn-derive: unknown option " << arg << "\n";
      return 2;
    }
  }
  if (urdf.empty() || frame.empty() || out.empty())
  {
    std::cerr << "ospnn-derive: --urdf, --frame and --out are required\n";
    return 2;
  }
  try
  {
    pinocchio::Model model;
    pinocchio::urdf::buildModel(urdf, model);
    if (!lock.empty())
    {
      std::vector<pinocchio::JointIndex> locked;
      Eigen::VectorXd reference = pinocchio::neutral(model);
      for (const auto & [name, value] : parse_locks(lock))
      {
        if (!model.existJointName(name))
        {
          std::cerr << "ospnn-derive: --lock names unknown joint '" << name << "'\n";
          return 2;
        }
        const pinocchio::JointIndex id = model.getJointId(name);
        if (model.nqs[id] != 1)
        {
          std::cerr << "ospnn-derive: --lock joint '" << name << "' is not a 1-DoF joint\n";
          return 2;
        }
        reference[model.idx_qs[id]] = value;
        locked.push_back(id);
      }
      model = pinocchio::buildReducedModel(model, locked, reference);
    }
    if (!armature.empty())
    {
      const std::vector<double> values = parse_list(armature);
      if (static_cast<int>(values.size()) != model.nv)
      {
        std::cerr << "ospnn-derive: --armature has " << values.size()
                  << " values, the model has nv = " << model.nv << "\n";
        return 2;
      }
      for (int k = 0; k < model.nv; ++k)
        model.armature[k] = values[k];
    }
    if (!model.existFrame(frame))
    {
      std::cerr << "ospnn-derive: no frame named '" << frame << "' in " << urdf << "\n";
      return 2;
    }
    const pinocchio::FrameIndex frame_id = model.getFrameId(frame);
    // The nominal forms (constants inside) and the parametric ones (pi as the last input),
    // through the same algorithm instantiations.
    const ospnn_derive::Variant nominal = ospnn_derive::nominal_variant(model);
    const ospnn_derive::Variant parametric = ospnn_derive::parametric_variant(model);
    for (const ospnn_derive::Variant * v : {&nominal, &parametric})
    {
      ospnn_derive::derive_inertia(*v, out);
      ospnn_derive::derive_coriolis(*v, out);
      ospnn_derive::derive_gravity_rnea(*v, out);
      ospnn_derive::derive_aba(*v, out);
    }
    ospnn_derive::derive_kinematics(nominal.model, frame_id, out);
  }
  catch (const std::exception & error)
  {
    std::cerr << "ospnn-derive: " << error.what() << "\n";
    return 2;
  }
  return 0;
}
