# The generalist (docs/GENERALIST.md): open_room's team (2 anchors + 2 auxiliaries, l = 7 (15 x 15),
# rho = 20, Delta = 1, Rmax = 400, T = 1000, decentralized maps, connected spawn) trained on a pool of
# 30 x 30 floor plans instead of one map, to be evaluated zero-shot on open_room, two_room,
# four_room and on plans of an unseen seed (python -m galopp.generalist). The train section is
# open_room's (configs/open_room.yaml: the recipe of docs/results/learning/recipe, the mask and the
# last-action input of docs/results/learning/mask_last_action, staggered episodes, the reward
# tail and the staleness guard); no results of this config are measured yet.
env:
  # Floor plans (vecenv/floor_plan.h): 1024 plans made from the train seed, each env drawing its
  # map from the pool; the pool at these keys is drawn in docs/results/floor_plans.
  map: rooms
  random_height: 30
  random_width: 30
  # The generator's defaults (docs/results/floor_plans: 9-18 rooms per 30 x 30 plan, free
  # fraction 0.81-0.86, one corridor).
  room_side_min: 4
  room_side_max: 12
  door_width: 2
  corridor_width: 2
  num_agents: 4
  num_anchors: 2
  sensing_range: 7
  comm_range: 20
  map_sharing: decentralized
  episode_length: 1000
train:
  # A start: open_room's budget; not yet measured on the pool.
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
  stagger_episodes: true
  reward_tail_coef: 0.01
  # The plans differ in free cells (732 to 778 in the seed-1 pool), so the default reward scale
  # (1 / free cells, one number for every env) is refused: 1 / 763, the mean free-cell count of
  # that pool (galopp-maps' summary.csv), keeps the per-step reward about minus the mean
  # staleness of a cell, as on a single map.
  reward_scale: 0.0013111
  gamma: 0.99
  gae_lambda: 0.95
  eval_every: 2500000
  eval_mark_episodes: 50
  run_dir: runs/generalist_rooms
  eval_episodes: 100
  # The staleness guard as open_room's (docs/DECISIONS.md); its validation episodes (env seed 1)
  # draw their maps from the seed-1 pool, the evaluation's (seed 0) from the seed-0 pool.
  keep_best: true
  keep_best_guard: true
  keep_best_guard_staleness: true
  validation_episodes: 100
