# Quick preset: a small map and a short run that a 2-core laptop trains in minutes.
env:
  map: small_room
  num_agents: 2
  num_anchors: 1
  sensing_range: 5
  comm_range: 8
  episode_length: 100
train:
  total_env_steps: 640000
  num_envs: 32
  rollout_steps: 50
  epochs: 4
  minibatches: 4
  lr: 0.0005
  entropy_coef: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  run_dir: runs/quick
  eval_episodes: 100
  checkpoint_every_episodes: 5
