// Trainer tests, part trainer: The trainer: determinism, schedules, staggered episodes, the reward terms, the config
// checks, profiling, the data-parallel launcher's refusals and a short run that beats RS.
#include "tests/train_helpers.h"

namespace galopp {
namespace {

using namespace train_test;

TEST(Trainer, SameSeedSameLossesOtherSeedOther) {
  torch::set_num_threads(1);
  auto run = [](uint64_t seed) {
    TrainConfig cfg = tiny_train(temp_dir("det" + std::to_string(seed)));
    cfg.seed = seed;
    Trainer t(tiny_env(), cfg);
    std::vector<double> losses;
    for (int k = 0; k < 3; ++k) {
      const auto l = t.update();
      losses.push_back(l.policy_loss);
      losses.push_back(l.value_loss);
    }
    return losses;
  };
  EXPECT_EQ(run(5), run(5));
  EXPECT_NE(run(5), run(6));
}

TEST(Trainer, TraceUpdateWritesATraceAndATimeTable) {
  const std::string dir = temp_dir("trace");
  TrainConfig cfg = tiny_train(dir);
  cfg.trace_update = 2;
  Trainer t(tiny_env(), cfg);
  run_training(t, {false, false});
  EXPECT_FALSE(file_exists(dir + "/trace_update_1.json"));
  ASSERT_TRUE(file_exists(dir + "/trace_update_2.json"));
  std::ifstream in(dir + "/kernels_update_2.txt");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("update 2 traced"), std::string::npos) << text;
  EXPECT_NE(text.find("aten::"), std::string::npos) << text;  // the CPU ops of the update
}

// conv: dense trains like torch's convolutions within float rounding.
TEST(Trainer, DenseConvolutionsTrackDirect) {
  torch::set_num_threads(1);
  const auto a = four_updates("conv", "conv", "direct"), b = four_updates("conv", "conv", "dense");
  EXPECT_EQ(a.first, b.first);
  EXPECT_LT(max_difference(a.second, b.second), 1e-4) << "after 4 updates";
}

TEST(Trainer, RolloutMustAlignWithEpisodes) {
  TrainConfig cfg = tiny_train(temp_dir("align"));
  cfg.rollout_steps = 7;
  EXPECT_THROW(Trainer(tiny_env(), cfg), ValueError);
}

// action_mask: blocked: neither the trained nor the exported policy (argmax or sampled) ever
// sends a move into an obstacle or off the grid, checked against the map itself; without the
// mask the same setting does send such moves.
TEST(Trainer, ActionMaskNeverSendsABlockedMove) {
  torch::set_num_threads(1);
  auto blocked_sent = [](const std::string& mask) {
    GaloppNet loaded = train_and_export("mask_" + mask, [&](TrainConfig& c) { c.action_mask = mask; }).loaded;
    EXPECT_EQ(loaded->shape().mask_blocked, mask == "blocked");
    int64_t blocked = 0;
    for (bool sampled : {false, true}) {
      VecEnv env(tiny_env(), 16, 3);
      PolicyFn policy = learned_policy(loaded, sampled);
      const MapPool& pool = env.pool();
      for (int step = 0; step < 60; ++step) {
        policy(env);
        auto pos = env.buffer(Buffer::kPosition).accessor<int32_t, 3>();
        auto act = env.actions().accessor<int32_t, 2>();
        auto map_id = env.buffer(Buffer::kMapId).accessor<int32_t, 1>();
        for (int e = 0; e < 16; ++e) {
          for (int i = 0; i < 2; ++i) {
            static const int dr[] = {0, -1, 1, 0, 0}, dc[] = {0, 0, 0, -1, 1};
            const int r = pos[e][i][0] + dr[act[e][i]], c = pos[e][i][1] + dc[act[e][i]];
            const bool off = r < 0 || c < 0 || r >= pool.height || c >= pool.width;
            blocked += act[e][i] != 0 &&
                       (off || pool.obstacles[(static_cast<size_t>(map_id[e]) * pool.height + r) * pool.width + c]);
          }
        }
        env.step();
      }
    }
    return blocked;
  };
  EXPECT_EQ(blocked_sent("blocked"), 0);
  EXPECT_GT(blocked_sent("none"), 0);  // the check can see a blocked move
}

// actor_last_action: 5 more actor inputs, the one-hot last action; the logits depend on it,
// a network that reads it refuses to run without it, and an exported policy keeps it.
TEST(Trainer, LastActionInputChangesTheLogitsAndExports) {
  torch::set_num_threads(1);
  NetShape shape{2, 11, 15, 15, 20, false};
  shape.last_action = true;
  GaloppNet net(shape);
  const int d = net->embedding_size();
  EXPECT_EQ(net->named_parameters()["agent1.weight"].sizes().vec(), (std::vector<int64_t>{2, d + 5, 500}));
  auto obs = torch::rand({4, 2, 2, 11, 11}), st = torch::rand({4, 2, 6});
  auto adj = torch::ones({4, 2, 2}, torch::kUInt8) - torch::eye(2, torch::kUInt8);
  {
    torch::NoGradGuard no_grad;
    const auto stay = net->policy_logits(obs, st, adj, torch::zeros({4, 2}, torch::kInt32));
    const auto left = net->policy_logits(obs, st, adj, torch::full({4, 2}, 3, torch::kInt32));
    EXPECT_FALSE(torch::allclose(stay, left));
    EXPECT_THROW(net->policy_logits(obs, st, adj), std::invalid_argument);
  }

  const ExportedRun run = train_and_export("last_action", [](TrainConfig& c) { c.actor_last_action = true; });
  Trainer& t = *run.trainer;
  GaloppNet loaded = run.loaded;
  EXPECT_TRUE(loaded->shape().last_action);
  torch::NoGradGuard no_grad;
  const auto last = torch::randint(0, 5, {4, 2}, torch::kInt32);
  EXPECT_TRUE(torch::allclose(t.net()->forward(obs, st, adj, last).logits, loaded->forward(obs, st, adj, last).logits,
                              1e-4, 1e-5));
  VecEnv env(tiny_env(), 4, 1);
  PolicyFn policy = learned_policy(loaded, false);
  for (int k = 0; k < 25; ++k) {  // across an episode's end
    policy(env);
    env.step();
  }
}

// With lr 0 nothing but the value normalizer and PopArt's rescale changes the critic: with
// popart its denormalized predictions stay those of before the update, without they jump
// with the normalizer's moments (the first update moves them from mean 0, variance 1).
TEST(Trainer, PopArtKeepsTheDenormalizedPredictions) {
  torch::set_num_threads(1);
  for (const bool popart : {true, false}) {
    TrainConfig cfg = tiny_train(temp_dir(std::string("popart_") + (popart ? "on" : "off")));
    cfg.lr = 0.0;
    cfg.lr_schedule = "constant";
    cfg.value_norm_window = 2;
    cfg.popart = popart;
    Trainer t(tiny_env(), cfg);
    const auto obs = t.env().obs().clone(), state = t.env().state().clone();
    auto value = [&] {
      torch::NoGradGuard no_grad;
      return t.value_norm().denormalize(t.net()->critic_value(t.net()->embed(obs, state)));
    };
    for (int u = 0; u < 3; ++u) {
      const auto before = value();
      const double mean_before = t.value_norm().mean.item<double>();
      t.update();
      EXPECT_NE(t.value_norm().mean.item<double>(), mean_before) << "update " << u;
      const double diff = (value() - before).abs().max().item<double>(), scale = before.abs().max().item<double>();
      if (popart) {
        EXPECT_LT(diff, 1e-4 * std::max(1.0, scale)) << "update " << u;
      } else if (u == 0) {
        EXPECT_GT(diff, 1e-2 * std::max(1.0, scale)) << "update " << u;
      }
    }
  }
}

TEST(Config, PopArtNeedsTheValueNormalizer) {
  TrainConfig t;
  t.value_norm = false;
  t.popart = true;
  EXPECT_NE(error_of([&] { t.validate("test"); }).find("popart"), std::string::npos);
  t.popart = false;
  t.value_norm_window = -1;
  EXPECT_NE(error_of([&] { t.validate("test"); }).find("value_norm_window"), std::string::npos);
}

// stagger_episodes: env e starts at time e T / E, so its first episode is shorter and the
// envs finish at their own steps; the log's return is the mean of the finished ones'.
TEST(Trainer, StaggeredEpisodesFinishAtTheirOwnSteps) {
  torch::set_num_threads(1);
  TrainConfig cfg = tiny_train(temp_dir("stagger"));
  cfg.stagger_episodes = true;  // T = 20, E = 4, K = 10: starts at 0, 5, 10, 15
  Trainer t(tiny_env(), cfg);
  EXPECT_TRUE(torch::equal(t.env().buffer(Buffer::kT).to(torch::kInt64), torch::tensor({0, 5, 10, 15}, torch::kInt64)));
  const UpdateLog first = t.update();  // 10 steps: the envs started at 10 and 15 finish
  EXPECT_TRUE(torch::equal(t.env().buffer(Buffer::kEpisodesDone).to(torch::kInt64),
                           torch::tensor({0, 0, 1, 1}, torch::kInt64)));
  const auto stats = t.env().buffer(Buffer::kEpisodeStats);
  // The env counts time, not steps since the start: a shortened episode ends at t = T too
  // (its per-step statistics are divided by T; its return is the sum of its own steps).
  EXPECT_EQ(stats[2][kStatLength].item<double>(), 20);
  EXPECT_EQ(stats[3][kStatLength].item<double>(), 20);
  EXPECT_EQ(first.episodes, 1);
  EXPECT_NEAR(first.episode_return, 0.5 * (stats[2][kStatReturn].item<double>() + stats[3][kStatReturn].item<double>()),
              1e-6 * std::abs(first.episode_return));
  const UpdateLog second = t.update();  // steps 11-20: the envs started at 0 and 5 finish
  EXPECT_TRUE(torch::equal(t.env().buffer(Buffer::kEpisodesDone).to(torch::kInt64),
                           torch::tensor({1, 1, 1, 1}, torch::kInt64)));
  EXPECT_EQ(second.episodes, 1);
  // Without it every env finishes at step 20, in the second update.
  TrainConfig lock = tiny_train(temp_dir("lockstep"));
  Trainer l(tiny_env(), lock);
  EXPECT_EQ(l.update().episodes, 0);
  EXPECT_EQ(l.env().buffer(Buffer::kEpisodesDone).sum().item<int64_t>(), 0);
  EXPECT_EQ(l.update().episodes, 1);
}

TEST(Trainer, LinearEntropyScheduleChangesTheObjective) {
  torch::set_num_threads(1);
  auto first_entropy_loss = [](const std::string& schedule, double coef) {
    TrainConfig cfg = tiny_train(temp_dir("ent_" + schedule + std::to_string(coef)));
    cfg.entropy_schedule = schedule;
    cfg.entropy_coef = coef;
    cfg.entropy_coef_final = 0.0;
    Trainer t(tiny_env(), cfg);
    std::vector<double> pl;
    for (int k = 0; k < 8; ++k) pl.push_back(t.update().policy_loss);
    return pl;
  };
  const auto constant0 = first_entropy_loss("constant", 0.0);
  const auto linear = first_entropy_loss("linear", 5.0);
  const auto constant5 = first_entropy_loss("constant", 5.0);
  // Update 1 uses coef 5 in both linear and constant-5 runs: the same first update.
  EXPECT_EQ(linear[0], constant5[0]);
  EXPECT_NE(linear[0], constant0[0]);
  // Later updates diverge from the constant-5 run as the coefficient decays.
  EXPECT_NE(linear.back(), constant5.back());
}

// A short CPU run of the quick preset's setting must clearly beat RS.
TEST(Trainer, ShortRunBeatsRandomSearch) {
  EnvConfig env = tiny_env();
  env.episode_length = 100;
  TrainConfig cfg = tiny_train(temp_dir("beat_rs"));
  cfg.num_envs = 32;
  cfg.rollout_steps = 50;
  cfg.epochs = 4;
  cfg.minibatches = 4;
  cfg.lr = 5e-4;
  cfg.gamma = 0.95;
  cfg.total_env_steps = 120000;
  cfg.num_threads = 0;
  cfg.checkpoint_every_episodes = 0;
  torch::set_num_threads(2);
  Trainer t(env, cfg);
  run_training(t, {false, false});
  EvalOptions opt;
  opt.episodes = 50;
  opt.progress = false;
  const auto learned = evaluate(env, "galopp-sampled", learned_policy(t.net(), true), opt);
  const auto rs = evaluate(env, "rs", baseline_policy(kBaselineRS), opt);
  RecordProperty("galopp_return", std::to_string(learned.episode_return.mean));
  RecordProperty("rs_return", std::to_string(rs.episode_return.mean));
  // Returns are negative: beating RS by a margin means at most 70% of RS's penalty.
  EXPECT_GT(learned.episode_return.mean, 0.7 * rs.episode_return.mean)
      << "galopp " << learned.episode_return.mean << " vs rs " << rs.episode_return.mean;
}

TEST(Config, SetOverridesAreCheckedForTheirCommand) {
  const auto t = split_overrides({"num_agents=3", "lr=0.1"}, "train");
  EXPECT_EQ(t.env, std::vector<std::string>{"num_agents=3"});
  EXPECT_EQ(t.train, std::vector<std::string>{"lr=0.1"});
  const auto e = split_overrides({"map=two_room"}, "eval");
  EXPECT_EQ(e.env, std::vector<std::string>{"map=two_room"});
  EXPECT_TRUE(e.train.empty());
  for (const std::string cmd : {"eval", "bench", "soak", "train"}) {
    expect_all_in(error_of([&] { split_overrides({"num_agentz=3"}, cmd); }), {"'num_agentz'", "galopp " + cmd});
  }
  for (const std::string cmd : {"eval", "bench", "soak"}) {
    expect_all_in(error_of([&] { split_overrides({"lr=0.1"}, cmd); }), {"'lr'", "galopp " + cmd, "train key"});
  }
  expect_all_in(error_of([] { split_overrides({"lr"}, "train"); }), {"'lr'", "key=value"});
}

TEST(Config, MisspelledSectionsAndStrayKeysAreErrorsNamingTheFile) {
  const std::string trian = "env:\n  map: two_room\ntrian:\n  lr: 0.1\n";
  expect_all_in(error_of([&] { EnvConfig::from_yaml_string(trian, "a.yaml"); }), {"'trian'", "a.yaml"});
  expect_all_in(error_of([&] { TrainConfig::from_yaml_string(trian, "a.yaml"); }), {"'trian'", "a.yaml"});
  // A flat file with a misspelled section.
  const std::string flat_trian = "map: two_room\ntrian:\n  lr: 0.1\n";
  expect_all_in(error_of([&] { EnvConfig::from_yaml_string(flat_trian, "b.yaml"); }), {"'trian'", "b.yaml"});
  expect_all_in(error_of([&] { TrainConfig::from_yaml_string(flat_trian, "b.yaml"); }), {"'trian'", "b.yaml"});
  // Env keys at the top level beside a train: section are env keys.
  const std::string beside = "map: two_room\nnum_agents: 3\ntrain:\n  lr: 0.1\n";
  const EnvConfig env = EnvConfig::from_yaml_string(beside, "c.yaml");
  EXPECT_EQ(env.map, "two_room");
  EXPECT_EQ(env.num_agents, 3);
  EXPECT_DOUBLE_EQ(TrainConfig::from_yaml_string(beside, "c.yaml").lr, 0.1);
  // Env keys both at the top level and under env: is ambiguous.
  const std::string both = "map: two_room\nenv:\n  num_agents: 3\n";
  expect_all_in(error_of([&] { EnvConfig::from_yaml_string(both, "d.yaml"); }), {"'map'", "d.yaml"});
  // A train key where env keys go, read by either loader.
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("lr: 0.1\n", "e.yaml"); }), {"'lr'", "e.yaml"});
  expect_all_in(error_of([] { EnvConfig::from_yaml_string("lr: 0.1\n", "e.yaml"); }), {"'lr'", "e.yaml"});
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("env:\n  lr: 0.1\n", "f.yaml"); }), {"'lr'", "f.yaml"});
  // An env key under train: and an unknown key under train:.
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("train:\n  map: x\n", "g.yaml"); }), {"'map'", "g.yaml"});
  expect_all_in(error_of([] { TrainConfig::from_yaml_string("train:\n  lrr: 1\n", "h.yaml"); }), {"'lrr'", "h.yaml"});
}

TEST(Config, ShippedConfigsLoad) {
  for (const char* name : {"four_room", "open_room", "open_room_long", "quick", "two_room"}) {
    const std::string path = std::string(GALOPP_SOURCE_DIR) + "/configs/" + name + ".yaml";
    EXPECT_EQ(error_of([&] { EnvConfig::from_yaml_file(path); }), "") << path;
    EXPECT_EQ(error_of([&] { TrainConfig::from_yaml_file(path); }), "") << path;
  }
  EXPECT_EQ(EnvConfig::from_yaml_file(std::string(GALOPP_SOURCE_DIR) + "/configs/quick.yaml").map, "small_room");
}

TEST(Config, GradientClipAndMinibatchesAreChecked) {
  TrainConfig c;
  c.max_grad_norm = 0;
  expect_all_in(error_of([&] { c.validate("t.yaml"); }), {"max_grad_norm", "t.yaml"});
  TrainConfig d;
  d.num_envs = 4;
  d.rollout_steps = 10;
  d.minibatches = 3;
  expect_all_in(error_of([&] { d.validate("u.yaml"); }), {"minibatches = 3", "40", "u.yaml"});
  d.minibatches = 4;
  EXPECT_EQ(error_of([&] { d.validate("u.yaml"); }), "");
}

// reward_scale: 0 (1 / free cells) is one number for every env: a random pool's maps have
// other free-cell counts, so it is refused there; an explicit scale is accepted.
TEST(Trainer, RewardScaleZeroNeedsMapsOfOneFreeCellCount) {
  EnvConfig env = tiny_env();
  env.map = "random";
  env.random_height = 12;
  env.random_width = 12;
  env.pool_size = 16;
  TrainConfig cfg = tiny_train(temp_dir("reward_scale"));
  expect_all_in(error_of([&] { Trainer t(env, cfg); }), {"reward_scale", "random"});
  cfg.reward_scale = 0.01;
  EXPECT_EQ(error_of([&] { Trainer t(env, cfg); }), "");
}

// reward_tail_coef: the learner's reward gains c x (free cells) x the stalest cell's R, which at
// step k of a fresh episode is an integer in [-(k + 1), 0] (Delta = 1); the env's reward, the
// logged return and the trajectory (same seed) are unchanged.
TEST(Trainer, RewardTailCoefAddsTheStalestCell) {
  torch::set_num_threads(1);
  TrainConfig cfg = tiny_train(temp_dir("tail0"));
  Trainer plain(tiny_env(), cfg);
  cfg.run_dir = temp_dir("tail1");
  cfg.reward_tail_coef = 0.5;
  Trainer tail(tiny_env(), cfg);
  const auto log0 = plain.update();
  const auto log1 = tail.update();
  EXPECT_DOUBLE_EQ(log0.episode_return, log1.episode_return);
  EXPECT_TRUE(torch::equal(plain.env().buffer(Buffer::kPenalty), tail.env().buffer(Buffer::kPenalty)));
  // reward_scale 0 is 1 / free cells, so the term is c x the stalest cell's R.
  const auto worst = (tail.rollout_rewards() - plain.rollout_rewards()) / 0.5;  // [K, E]
  const int64_t K = cfg.rollout_steps;
  const auto k1 = torch::arange(1, K + 1, torch::kFloat32).unsqueeze(1);
  EXPECT_TRUE((worst <= 1e-4).all().item<bool>());
  EXPECT_TRUE((worst >= -k1 - 1e-4).all().item<bool>());
  EXPECT_LT((worst - worst.round()).abs().max().item<float>(), 1e-3);
  EXPECT_LT(worst.min().item<float>(), -0.5);  // some cell is stale: the term is there
  EXPECT_FALSE(error_of([&] {
                 TrainConfig bad;
                 bad.reward_tail_coef = -1;
                 bad.validate("t.yaml");
               }).empty());
}

// The binary cannot make a Gloo group (no gloo headers in the wheel): CPU ranks started
// without a launcher are refused, naming both launchers; bad rank variables name the values.
TEST(Distributed, TheBinaryRefusesCpuRanksAndBadRankVariables) {
  setenv("WORLD_SIZE", "2", 1);
  setenv("RANK", "0", 1);
  const std::string cpu = testing::error_of([] { collective_from_environment("cpu"); });
  EXPECT_NE(cpu.find("--nproc-per-node"), std::string::npos) << cpu;
  EXPECT_NE(cpu.find("-m galopp.distributed"), std::string::npos) << cpu;
  setenv("RANK", "2", 1);
  const std::string rank = testing::error_of([] { rank_environment(); });
  EXPECT_NE(rank.find("RANK = 2, WORLD_SIZE = 2"), std::string::npos) << rank;
  setenv("RANK", "x", 1);
  EXPECT_NE(testing::error_of([] { rank_environment(); }).find("RANK=x: expected an integer"), std::string::npos);
  unsetenv("WORLD_SIZE");
  unsetenv("RANK");
  EXPECT_EQ(collective_from_environment("cpu"), nullptr);  // one process: no group
  if (!torch::cuda::is_available()) {
    EXPECT_NE(testing::error_of([] { resolve_device("cuda", 0); }).find("no CUDA device"), std::string::npos);
  } else {
    const int count = static_cast<int>(torch::cuda::device_count());
    const std::string past = testing::error_of([count] { resolve_device("cuda", count); });
    EXPECT_NE(past.find("cuda:" + std::to_string(count) + " (LOCAL_RANK)"), std::string::npos) << past;
  }
}

}  // namespace
}  // namespace galopp
