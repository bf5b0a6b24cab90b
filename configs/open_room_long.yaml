# The paper's open_room setting trained past the paper's budget: the run of
# docs/results/open_room_h100 (GALOPP beats GS after ~220M env-steps; 336M in 9.5 minutes
# on one H100 at ~662k env-steps/s). 500M env-steps is the learning-rate schedule's span.
env:
  map: open_room
  num_agents: 4
  num_anchors: 2
  sensing_range: 7
  comm_range: 20
  episode_length: 1000
train:
  total_env_steps: 500000000
  num_envs: 4096
  rollout_steps: 100
  epochs: 4
  minibatches: 8
  lr: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  entropy_coef: 0.01
  device: cuda
  run_dir: runs/open_room_long
  checkpoint_every_episodes: 5
  eval_episodes: 100
