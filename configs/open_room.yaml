# The paper's open_room setting: 2 anchors + 2 auxiliaries, l = 7 (15 x 15), rho = 20, Delta = 1,
# Rmax = 400, T = 1000, decentralized maps, connected spawn; budget 30,000 episodes x 1000 steps,
# trained with the recipe of docs/results/learning/recipe plus the blocked-move mask and the last-action
# input of docs/results/learning/mask_last_action (the train defaults, docs/TRAINING.md), with
# staggered episodes (docs/results/learning/staggered_episodes).
env:
  map: open_room
  num_agents: 4
  num_anchors: 2
  sensing_range: 7
  comm_range: 20
  map_sharing: decentralized
  episode_length: 1000
train:
  total_env_steps: 30000000
  num_envs: 4096
  rollout_steps: 25
  epochs: 8
  minibatches: 4
  lr: 0.002
  entropy_coef: 0.01
  entropy_schedule: linear
  entropy_coef_final: 0.0
  actor_input: concat
  action_mask: blocked
  actor_last_action: true
  # Staggered episodes: on an H100 every map and seed beat GS by >= 8 standard errors, argmax and
  # sampled (open_room +29.4%, two_room +16.2%, four_room +17.2% mean of seeds 1-3, 30M env-steps;
  # docs/results/learning/staggered_episodes). Lock step (false) gave 8/9 seeds.
  stagger_episodes: true
  # The stalest cell in the learner's reward: on an H200, seeds 1-3 at 30M env-steps, the argmax
  # policy's worst staleness over 100 episodes is 117 / 89 / 233 against GS's 323 (without it:
  # 275 / 400 / 334 in docs/results/learning/staggered_episodes), at the same gain over GS (+29.1%
  # mean, z 36-48); 0.03 leaves a cell unseen all episode on 2 of 3 seeds
  # (docs/results/learning/reward_tail).
  reward_tail_coef: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  eval_every: 2500000
  eval_mark_episodes: 50
  run_dir: runs/open_room
  eval_episodes: 100
  # The staleness guard (docs/DECISIONS.md): the policy handed over is the latest mark within the
  # noise of the best among those whose 100 validation episodes (env seed 1, not the evaluation's
  # seed 0) have no episode worse than 2 x GS's mean and a worst staleness at most GS's. On an
  # H100, seeds 1-6 at 30M: argmax worst staleness 84-203 against GS's 323 on 6 of 6 seeds; seed 1
  # trains exactly as the main job without the guard (the same marks), which hands over its 30M
  # mark (worst staleness 400); the guard keeps its 20M one (203)
  # (docs/results/learning/staleness_guard).
  keep_best: true
  keep_best_guard: true
  keep_best_guard_staleness: true
  validation_episodes: 100
