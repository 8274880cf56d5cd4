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
seed: 5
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
  eval_episodes: 20000
  checkpoint_freq: 320000
  final_eval_episodes: 100000
  warm_start:
    updates: 2000
    batch_size: 256
    learning_rate: 0.001
    final_learning_rate: 0.0001
    max_grad_norm: 1.0
    stages:
    - updates: 750
      batch_size: 1024
      learning_rate: 0.0001
      final_learning_rate: 1.0e-05
      max_grad_norm: 1.0
  warm_start_eval_every: 250
resume: null
init_from: null
train_stream_seed: 1000005
train_stream_start: 0
eval_stream_seed: 2000005
heldout_stream_seed: 3000005
command: 'effcomm train --seed 5 --run-dir runs/zoo/rmaddpg/GuideScout-v0_16 --threads
  2 --hyperparams ''warm_start={updates: 2000, batch_size: 256, learning_rate: 1.0e-3,
  final_learning_rate: 1.0e-4, max_grad_norm: 1.0, stages: [{updates: 750, batch_size:
  1024, learning_rate: 1.0e-4, final_learning_rate: 1.0e-5, max_grad_norm: 1.0}]}'''
threads: 2
device: cpu
commit: ef2ef1b41cd89e942541a8d29e6211c4070d5a69
dirty: false
dirty_files: []
versions:
  python: 3.11.7
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  numpy: 2.4.6
started: '2026-12-17T07:45:28Z'
warm_start:
  updates: 2750
  resumed_at: 0
  return: -0.9289385080337524
  p_fail_batch: 0.0
  seconds: 1215.1
  eval_episodes: 20000
  eval_p_fail: 5.0e-05
finished: '2026-12-17T08:05:45Z'
wall_seconds: 1217.3
timesteps_done: 0
updates_done: 0
episodes_done: 0
best: null
final_eval:
  episodes: 100000
  failures: 23
  p_fail: 0.00023
  ci95:
  - 0.00015327308240416538
  - 0.0003451223601470861
