# Quick preset: a small map and a short run that a 2-core laptop trains in minutes, with the
# recipe of docs/results/learning/recipe (lr 2e-3, entropy annealed to 0, actors reading
# [embedding, GCN]) with the blocked-move mask and the last-action input of
# docs/results/learning/mask_last_action; measured on 2 cores in docs/results/quick_cpu.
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
  # 6 epochs, not the recipe's 8: the same quality on 3 seeds in 23% less time on 2 cores
  # (docs/results/quick_cpu, findings: `epochs: 6`).
  epochs: 6
  # Staggered episodes (as the map configs): over seeds 1-6 argmax beats GS by >= 7.6 standard
  # errors on every seed with no waiting episode; in lock step it waited on seed 6 (z 1.5)
  # (docs/results/quick_cpu, findings: `epochs: 6`).
  stagger_episodes: true
  minibatches: 4
  lr: 0.002
  entropy_coef: 0.01
  entropy_schedule: linear
  entropy_coef_final: 0.0
  actor_input: concat
  action_mask: blocked
  actor_last_action: true
  # Narrower hidden layers than the paper's 500 and 256 (every map config keeps those): on this
  # 15 x 15 map with 2 agents, targets 1 and 2 hold on 15 of 16 seeds with 128 and 64 (one
  # seed's argmax loops in 1 of 100 episodes), and the main job's learning costs 0.19 s per
  # update on 2 cores instead of 0.78-0.9 s (docs/results/quick_cpu, findings: narrower layers).
  hidden1: 128
  hidden2: 64
  # The stalest cell in the learner's reward: on 3 seeds R_avg level with the defaults, and no cell left
  # unseen longer than GS leaves one, argmax and sampled (docs/results/quick_cpu, findings: `reward_tail_coef`).
  reward_tail_coef: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  run_dir: runs/quick
  eval_episodes: 100
  eval_every: 64000
  eval_mark_episodes: 50
  # The marks' policies are validated on 200 other episodes (env seed 1), and the run keeps the
  # latest mark within the noise of the best among those with no validation episode worse than
  # 2 x GS's mean (a loop): seed 11's last marks loop in 1 of 100 episodes and the guard keeps
  # its 384k mark instead (docs/results/quick_cpu, findings: the loop guard).
  keep_best: true
  keep_best_guard: true
  validation_episodes: 200
  checkpoint_every_episodes: 5
