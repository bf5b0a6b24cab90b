# The paper's two_room setting: 1 anchor + 2 auxiliaries (its two_room team), l = 7 (15 x 15), rho = 20, Delta = 1,
# Rmax = 400, T = 1000, decentralized maps, connected spawn; budget 30,000 episodes x 1000 steps,
# trained with the recipe of docs/results/learning/recipe plus the blocked-move mask and the last-action
# input of docs/results/learning/mask_last_action (the train defaults, docs/TRAINING.md), with
# staggered episodes (docs/results/learning/staggered_episodes).
env:
  map: two_room
  num_agents: 3
  num_anchors: 1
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
  gamma: 0.99
  gae_lambda: 0.95
  eval_every: 2500000
  eval_mark_episodes: 50
  run_dir: runs/two_room
  eval_episodes: 100
