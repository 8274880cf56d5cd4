algo: rmaddpg
env_id: effcomm/GuideScout-v0
env:
  height: 512
  width: 512
  k: 32.0
  steps_max: 45
  snr_db: 0.0
  reward_distance: after
  context: true
  snr_db_range: null
  observe_snr: false
seed: 1
hyperparams:
  n_timesteps: 0
  n_envs: 32
  learning_rate: 0.001
  gamma: 0.99
  tau: 0.05
  batch_size: 1024
  noise_decay: 1500
  noise_scale: 1.0
  noise_min: 0.0
  buffer_size: 1000000
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 2
  policy_delay: 2
  max_grad_norm: null
  actor_start: 0
  target_policy_noise: 0.0
  target_noise_clip: 0.5
  policy_kwargs:
    net_arch:
    - 64
    - 64
    gru_size: 64
  eval_freq: 32000
  eval_episodes: 50000
  checkpoint_freq: 320000
  final_eval_episodes: 100000
  warm_start:
    updates: 0
  warm_start_eval_every: 250
  shac:
    updates: 4000
    horizon: 15
    batch_size: 1024
    learning_rate: 0.0001
    final_learning_rate: 1.0e-05
    critic_learning_rate: 0.001
    critic_iterations: 4
    critic_minibatches: 4
    lam: 0.95
    gamma: 0.99
    max_grad_norm: 1.0
    value_net_arch:
    - 128
    - 128
    value_tau: 0.8
    actor_tau: 0.05
    critic_warmup: 200
    deploy: online
    memory_gradient: false
  shac_eval_every: 250
resume: null
init_from: runs/shac/GuideScout-v0_1/final_model.zip
budget: null
train_stream_seed: 1000001
train_stream_start: 0
eval_stream_seed: 2000001
heldout_stream_seed: 3000001
command: effcomm train --init-from runs/shac/GuideScout-v0_1/final_model.zip --hyperparams-file
  agents/hyperparams/rmaddpg_shac.yml --snr-db 0 --steps-max 45 --seed 1 --run-dir
  runs/shac/GuideScout-v0_4 --threads 1
threads: 1
device: cpu
commit: 7af75a48114f75bbb4217fb259d1a3d1511b300d
dirty: false
dirty_files: []
hardware:
  cpu: AMD EPYC
  cores: 2
  machine: x86_64
versions:
  python: 3.11.7
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  numpy: 2.4.6
started: '2026-12-23T22:55:50Z'
shac:
  updates: 4000
  objective: 0.2678459882736206
  window_reward: -0.018375953659415245
  episodes_ended: 925
  p_fail_batch: 0.0
  learning_rate: 9.999999999999999e-06
  grad_norm: 0.624943196773529
  value_loss: 2.31398868560791
  value_loss_last: 2.3157734870910645
  target_mean: 5.231553077697754
  resumed_at: 0
  seconds: 6356.0
  eval_episodes: 50000
  deployed: online
  eval_p_fail_online: 0.0001
  eval_p_fail_averaged: 0.0
finished: '2026-12-24T00:41:49Z'
wall_seconds: 6359.5
timesteps_done: 0
timesteps_per_second: 0.0
cpu_seconds: 2735.5
timesteps_per_cpu_second: 0.0
updates_done: 0
episodes_done: 0
best: null
final_eval:
  episodes: 100000
  failures: 0
  p_fail: 0.0
  ci95:
  - 0.0
  - 3.841311258303963e-05
