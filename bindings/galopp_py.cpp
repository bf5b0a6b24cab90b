// Python access (module galopp._galopp): configs, VecEnv with zero-copy torch tensors,
// baselines, evaluation, the trainer, policies and renders. Built against the same LibTorch
// and torch's own pybind11, so tensors cross as the same TensorImpl (no copy).
#include <torch/extension.h>
#include <torch/csrc/distributed/c10d/ProcessGroup.hpp>

#include <algorithm>
#include <optional>
#include <sstream>

#include "apps/cli.h"
#include "common/config_keys.h"
#include "common/errors.h"
#include "train/checkpoint.h"
#include "train/learned_policy.h"
#include "train/mappo.h"
#include "train/runner.h"
#include "vecenv/evaluate.h"
#include "vecenv/planner.h"
#include "vecenv/render.h"

namespace py = pybind11;
using namespace galopp;

namespace {

// Python value -> the text form the config tables parse.
std::string to_text(const py::handle& v) {
  if (py::isinstance<py::bool_>(v)) return v.cast<bool>() ? "true" : "false";
  if (py::isinstance<py::str>(v)) return v.cast<std::string>();
  if (py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v)) return py::str(v).cast<std::string>();
  throw TypeError("config value " + py::repr(v).cast<std::string>() + ": expected bool, int, float or str");
}

template <class Config>
void set_all(Config& cfg, const py::dict& values, const std::string& source) {
  for (const auto& kv : values) cfg.set(kv.first.cast<std::string>(), to_text(kv.second), source);
  cfg.validate(source);
}

// "key: value" lines -> dict of strings, in order.
py::dict yaml_lines_to_dict(const std::string& yaml) {
  py::dict out;
  for (const auto& [key, value] : config::yaml_lines(yaml)) out[py::str(key)] = value;
  return out;
}

torch::Device parse_device(const std::string& s) {
  try {
    return torch::Device(s);
  } catch (const std::exception&) {
    throw ValueError("device '" + s + "': expected 'cpu' or 'cuda[:index]'");
  }
}

// A torch.distributed ProcessGroup (Gloo, NCCL, ...) -> the trainer's collective; None -> none.
// The rank's CUDA device is cuda:LOCAL_RANK (torchrun's), else cuda:RANK of the group.
std::shared_ptr<Collective> collective_of(const py::object& group) {
  if (group.is_none()) return nullptr;
  auto pg = group.cast<c10::intrusive_ptr<c10d::ProcessGroup>>();
  const char* local = std::getenv("LOCAL_RANK");
  const int local_rank = local && *local ? std::atoi(local) : pg->getRank();
  return std::make_shared<Collective>(std::move(pg), local_rank);
}

py::dict buffers_of(const VecEnv& env) {
  py::dict out;
  for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) {
    out[buffer_name(static_cast<Buffer>(b))] = env.buffer(static_cast<Buffer>(b));
  }
  return out;
}

py::dict metrics_dict(const EvalMetrics& m) {
  auto ms = [](const MeanStd& x) { return py::make_tuple(x.mean, x.std); };
  py::dict d;
  d["policy"] = m.policy;
  d["episodes"] = m.episodes;
  d["episode_return"] = ms(m.episode_return);
  d["disconnection_pct"] = ms(m.disconnection_pct);
  d["mean_staleness"] = ms(m.mean_staleness);
  d["fresh_fraction"] = ms(m.fresh_fraction);
  d["worst_staleness"] = ms(m.worst_staleness);
  d["worst_staleness_max"] = m.worst_staleness_max;
  d["seconds"] = m.seconds;
  return d;
}

py::dict log_dict(const UpdateLog& l) {
  py::dict d;
  d["update"] = l.update;
  d["env_steps"] = l.env_steps;
  d["sps"] = l.sps;
  d["episodes"] = l.episodes;
  d["episode_return"] = l.episodes ? py::cast(l.episode_return) : py::none();
  d["disconnection_pct"] = l.episodes ? py::cast(l.disconnection_pct) : py::none();
  d["policy_loss"] = l.policy_loss;
  d["value_loss"] = l.value_loss;
  d["entropy"] = l.entropy;
  d["approx_kl"] = l.approx_kl;
  d["clipfrac"] = l.clipfrac;
  d["explained_variance"] = l.explained_variance;
  d["lr"] = l.lr;
  return d;
}

struct Policy {
  GaloppNet net{nullptr};
  torch::Device device = torch::kCPU;
  std::string path;        // the file it was loaded from ("" for a trainer's policy)
  std::string env_config;  // the env config it was trained for (EnvConfig::to_yaml; "" when unknown)
};

}  // namespace

PYBIND11_MODULE(_galopp, m) {
  m.doc() = "galopp: multi-agent persistent monitoring with localization constraints (GALOPP)";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const TypeError& e) {
      PyErr_SetString(PyExc_TypeError, e.what());
    } catch (const ValueError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  py::class_<EnvConfig>(m, "EnvConfig", "Environment configuration (SPEC.md); keyword arguments set keys")
      .def(py::init([](py::kwargs kw) {
        EnvConfig c;
        set_all(c, kw, "EnvConfig(...)");
        return c;
      }))
      .def_static("from_dict",
                  [](const py::dict& d) {
                    EnvConfig c;
                    set_all(c, d, "EnvConfig.from_dict");
                    return c;
                  })
      .def_static("from_yaml", &EnvConfig::from_yaml_file, py::arg("path"))
      .def("set",
           [](EnvConfig& c, const std::string& k, const py::object& v) {
             c.set(k, to_text(v), "EnvConfig.set");
             c.validate("EnvConfig.set");
           })
      .def("to_dict", [](const EnvConfig& c) { return yaml_lines_to_dict(c.to_yaml()); })
      .def("to_yaml", &EnvConfig::to_yaml)
      .def_static("keys", &EnvConfig::keys)
      .def("__repr__", [](const EnvConfig& c) {
        return "EnvConfig(" + py::repr(yaml_lines_to_dict(c.to_yaml())).cast<std::string>() + ")";
      });

  py::class_<VecEnv>(m, "VecEnv", "E environments stepped in one call; buffers are torch tensors shared with C++")
      .def(py::init([](const EnvConfig& cfg, int num_envs, const std::string& device, uint64_t seed, int num_threads) {
             return std::make_unique<VecEnv>(cfg, num_envs, seed, parse_device(device), num_threads);
           }),
           py::arg("config"), py::arg("num_envs"), py::arg("device") = "cpu", py::arg("seed") = 0,
           py::arg("num_threads") = 0)
      .def(
          "reset",
          [](VecEnv& env, const std::optional<torch::Tensor>& mask) {
            {
              py::gil_scoped_release release;
              if (mask.has_value()) {
                env.reset(*mask);
              } else {
                env.reset();
              }
            }
            return buffers_of(env);
          },
          py::arg("mask") = py::none(),
          "Reset every env, or those where mask (bool or uint8 [E] on the env's device) is set: each starts its "
          "next episode, the others go on; returns the dict of exported buffers")
      .def(
          "step",
          [](VecEnv& env, const torch::Tensor& actions) {
            {
              py::gil_scoped_release release;
              env.step(actions);
            }
            return buffers_of(env);
          },
          py::arg("actions"), "Step with int32 actions [E, N] on the env's device (read in place)")
      .def(
          "step_inplace",
          [](VecEnv& env) {
            py::gil_scoped_release release;
            env.step();
          },
          "Step with the env's own action buffer, returning nothing (lowest overhead)")
      .def(
          "baseline_actions",
          [](VecEnv& env, const std::string& name) {
            {
              py::gil_scoped_release release;
              env.baseline_actions(parse_baseline(name));
            }
            return env.actions();
          },
          py::arg("policy"), "Fill the action buffer with rs, rsec or gs actions; returns it")
      .def("check_errors", &VecEnv::check_errors)
      .def("restart_episodes", &VecEnv::restart_episodes)
      .def("buffers", &buffers_of)
      .def(
          "buffer",
          [](const VecEnv& env, const std::string& name) {
            for (int b = 0; b < static_cast<int>(Buffer::kCount); ++b) {
              if (name == buffer_name(static_cast<Buffer>(b))) return env.buffer(static_cast<Buffer>(b));
            }
            throw ValueError("no buffer named '" + name + "'");
          },
          py::arg("name"))
      .def(
          "render", [](const VecEnv& env, int e, int scale) { return render_env(env, e, scale); },
          py::arg("env_index") = 0, py::arg("scale") = 16, "RGB uint8 image [H*scale, W*scale, 3] as a CPU tensor")
      .def_property_readonly("obs", &VecEnv::obs)
      .def_property_readonly("state", &VecEnv::state)
      .def_property_readonly("adjacency", &VecEnv::adjacency)
      .def_property_readonly("reward", &VecEnv::reward)
      .def_property_readonly("done", &VecEnv::done)
      .def_property_readonly("actions", &VecEnv::actions)
      .def_property_readonly("num_envs", &VecEnv::num_envs)
      .def_property_readonly("num_agents", &VecEnv::num_agents)
      .def_property_readonly("num_anchors", [](const VecEnv& e) { return e.dims().num_anchors; })
      .def_property_readonly("window", [](const VecEnv& e) { return e.dims().window; })
      .def_property_readonly("height", [](const VecEnv& e) { return e.dims().height; })
      .def_property_readonly("width", [](const VecEnv& e) { return e.dims().width; })
      .def_property_readonly("episode_length", [](const VecEnv& e) { return e.dims().episode_length; })
      .def_property_readonly(
          "max_free_cells",
          [](const VecEnv& e) {
            const auto& c = e.pool().free_count;
            return c.empty() ? 0 : *std::max_element(c.begin(), c.end());
          },
          "Most free cells of a map of the pool (the reward is >= -rmax x this)")
      .def_property_readonly("device", [](const VecEnv& e) { return e.device().str(); })
      .def_property_readonly("config", &VecEnv::config);

  py::class_<Policy>(m, "Policy", "A trained GALOPP policy")
      .def(
          "act",
          [](Policy& p, VecEnv& env, bool sampled) {
            learned_policy(p.net, sampled)(env);
            return env.actions();
          },
          py::arg("env"), py::arg("sampled") = false,
          "Fill env's action buffer (most probable action, or sampled); returns it")
      .def(
          "state_dict",
          [](const Policy& p) {
            py::dict d;
            for (const auto& kv : p.net->named_parameters()) d[py::str(kv.key())] = kv.value().detach();
            return d;
          },
          "Parameters by name (tensors shared with the network)")
      .def(
          "parameters",
          [](const Policy& p) {
            py::dict out;
            for (const auto& kv : p.net->named_parameters()) out[py::str(kv.key())] = kv.value().detach();
            return out;
          },
          "The network's parameters by name (tensors shared with the policy)")
      .def_property_readonly("num_agents", [](const Policy& p) { return p.net->shape().num_agents; })
      .def_property_readonly("window", [](const Policy& p) { return p.net->shape().window; })
      .def_property_readonly("height", [](const Policy& p) { return p.net->shape().height; })
      .def_property_readonly("width", [](const Policy& p) { return p.net->shape().width; })
      .def_property_readonly(
          "env_config", [](const Policy& p) { return p.env_config; },
          "The env config the policy was trained for (EnvConfig.to_yaml's text; '' when its file records none)");

  m.def(
      "load_policy",
      [](const std::string& path, const std::string& device) {
        Policy p;
        p.device = parse_device(device);
        p.net = load_policy(path, p.device);
        p.path = path;
        p.env_config = recorded_env_config(path);
        return p;
      },
      py::arg("path"), py::arg("device") = "cpu");

  m.def(
      "evaluate",
      [](const EnvConfig& cfg, const py::object& policy, int episodes, uint64_t seed, const std::string& device,
         int num_threads, bool sampled, bool allow_config_mismatch, int plan_candidates, int plan_depth) {
        EvalOptions opt;
        opt.episodes = episodes;
        opt.seed = seed;
        opt.device = parse_device(device);
        opt.num_threads = num_threads;
        opt.progress = false;
        PolicyFn fn;
        std::string name;
        if (py::isinstance<py::str>(policy)) {
          name = policy.cast<std::string>();
          if (name != "plan" && name != "rs" && name != "rsec" && name != "gs") {
            throw ValueError("policy '" + name + "': expected rs, rsec, gs, plan or a galopp.Policy");
          }
          fn = name == "plan" ? planner_policy({plan_candidates, plan_depth}, "galopp.evaluate")
                              : baseline_policy(parse_baseline(name));
        } else {
          name = sampled ? "galopp-sampled" : "galopp";
          const Policy& p = policy.cast<Policy&>();
          if (!allow_config_mismatch) {
            check_policy_env_config("policy " + (p.path.empty() ? std::string("of the trainer") : p.path), p.env_config,
                                    cfg, "allow_config_mismatch=True");
          }
          fn = learned_policy(p.net, sampled);
        }
        py::gil_scoped_release release;
        const auto metrics = evaluate(cfg, name, fn, opt);
        py::gil_scoped_acquire acquire;
        return metrics_dict(metrics);
      },
      py::arg("config"), py::arg("policy"), py::arg("episodes") = 100, py::arg("seed") = 0, py::arg("device") = "cpu",
      py::arg("num_threads") = 0, py::arg("sampled") = false, py::arg("allow_config_mismatch") = false,
      py::arg("plan_candidates") = PlannerOptions{}.candidates, py::arg("plan_depth") = PlannerOptions{}.depth,
      "The paper's protocol for a baseline name (rs, rsec, gs), the reference planner 'plan' (its budget: "
      "plan_candidates x plan_depth env-steps per env-step, docs/PLANNER.md) or a Policy; a Policy is refused on an "
      "env config other than the one it was trained for unless allow_config_mismatch");

  m.def(
      "cli",
      [](const std::vector<std::string>& args, const py::object& process_group) {
        auto dist = collective_of(process_group);
        std::vector<std::string> owned = args;
        std::vector<char*> argv;
        for (auto& a : owned) argv.push_back(a.data());
        argv.push_back(nullptr);
        py::gil_scoped_release release;
        return cli_main(static_cast<int>(owned.size()), argv.data(), dist);
      },
      py::arg("args"), py::arg("process_group") = py::none(),
      "Run the galopp command line (args as sys.argv, args[0] the program name) in this process; with a "
      "torch.distributed process group, `train` runs as this process's rank of it. Returns the exit code");

  py::class_<Trainer>(m, "Trainer", "MAPPO trainer (docs/TRAINING.md); train keys as a dict")
      .def(py::init([](const EnvConfig& env_cfg, const py::dict& train, const py::object& process_group) {
             TrainConfig t;
             set_all(t, train, "Trainer(train=...)");
             return std::make_unique<Trainer>(env_cfg, t, collective_of(process_group));
           }),
           py::arg("env_config"), py::arg("train") = py::dict(), py::arg("process_group") = py::none())
      .def(
          "update",
          [](Trainer& t) {
            UpdateLog l;
            {
              py::gil_scoped_release release;
              l = t.update();
            }
            return log_dict(l);
          },
          "One rollout and learning phase; returns the logged diagnostics")
      .def(
          "train",
          [](Trainer& t, bool resume, bool progress, bool overwrite) {
            py::gil_scoped_release release;
            RunOptions run;
            run.resume = resume;
            run.progress = progress;
            run.overwrite = overwrite;
            run_training(t, run);
          },
          py::arg("resume") = false, py::arg("progress") = false, py::arg("overwrite") = false,
          "Trains to total_env_steps in run_dir (see `galopp train`: a run_dir that holds a run needs resume or "
          "overwrite; resume needs a checkpoint)")
      .def(
          "save", [](Trainer& t, const std::string& path) { save_checkpoint(t, path); }, py::arg("path"))
      .def(
          "load", [](Trainer& t, const std::string& path) { load_checkpoint(t, path); }, py::arg("path"))
      .def(
          "export_policy", [](Trainer& t, const std::string& path) { export_policy(t, path); }, py::arg("path"))
      .def("policy",
           [](Trainer& t) {
             Policy p;
             p.net = t.net();
             p.device = t.device();
             p.env_config = t.env_config().to_yaml();
             return p;
           })
      .def_property_readonly(
          "env", [](Trainer& t) -> VecEnv& { return t.env(); }, py::return_value_policy::reference_internal)
      .def_property_readonly("env_steps", &Trainer::env_steps)
      .def_property_readonly("updates", &Trainer::updates);
}
