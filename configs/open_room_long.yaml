# The paper's open_room setting trained past the paper's budget, as in
# docs/results/long_training: 380M env-steps with the learning rate decayed linearly
# to zero over them (400 s on one H200 at ~955k env-steps/s; GALOPP passes GS after
# ~160M). Run 1 (docs/results/long_training) used a 500M schedule stopped at 336M. The
# paper's network (actor_input: gcn) and a constant entropy bonus, as those runs had. The
# recipe of configs/open_room.yaml beats GS within 30M instead (docs/results/learning/recipe).
env:
  map: open_room
  num_agents: 4
  num_anchors: 2
  sensing_range: 7
  comm_range: 20
  episode_length: 1000
train:
  total_env_steps: 380000000
  num_envs: 4096
  rollout_steps: 100
  epochs: 4
  minibatches: 8
  lr: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  entropy_coef: 0.01
  entropy_schedule: constant
  actor_input: gcn
  action_mask: none
  actor_last_action: false
  device: cuda
  run_dir: runs/open_room_long
  checkpoint_every_episodes: 20
  eval_episodes: 100
