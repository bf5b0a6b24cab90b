# The paper's network on open_room with the trainer's earlier cadence (before the recipe of
# docs/results/learning/recipe): the actor reads the GCN output alone (the paper's table), a constant
# entropy bonus, lr 3e-4, 1024 envs x 100 steps per update, 4 epochs. In 30M env-steps it does not
# reach GS (docs/results/learning/recipe, sweep `cadence`, variant `base`). Kept as the paper's exact network preset.
env:
  map: open_room
  num_agents: 4
  num_anchors: 2
  sensing_range: 7
  comm_range: 20
  episode_length: 1000
train:
  total_env_steps: 30000000
  num_envs: 1024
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
  run_dir: runs/paper_open_room
  eval_episodes: 100
