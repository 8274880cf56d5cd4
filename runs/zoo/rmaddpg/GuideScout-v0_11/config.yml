algo: rmaddpg
env_id: effcomm/GuideScout-v0
env:
  height: 512
  width: 512
  k: 32.0
  steps_max: 45
  snr_db: -5.0
  reward_distance: after
  context: true
  snr_db_range: null
  observe_snr: true
seed: 0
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
    updates: 1000
    batch_size: 1024
    learning_rate: 0.0001
    final_learning_rate: 1.0e-05
    max_grad_norm: 1.0
  warm_start_eval_every: 250
resume: null
init_from: runs/zoo/rmaddpg/GuideScoutSNR-v0_1/final_model.zip
train_stream_seed: 1000000
train_stream_start: 0
eval_stream_seed: 2000000
heldout_stream_seed: 3000000
command: 'effcomm train --init-from runs/zoo/rmaddpg/GuideScoutSNR-v0_1/final_model.zip
  --snr-db=-5 --observe-snr --seed 0 --run-dir runs/zoo/rmaddpg/GuideScout-v0_11 --threads
  1 --hyperparams ''warm_start={updates: 1000, batch_size: 1024, learning_rate: 1.0e-4,
  final_learning_rate: 1.0e-5, max_grad_norm: 1.0}'''
threads: 1
device: cpu
commit: dd72137744089fd6b889acb7599f170ced89262d
dirty: false
dirty_files: []
versions:
  python: 3.11.7
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  numpy: 2.4.6
started: '2026-12-17T02:01:14Z'
warm_start:
  updates: 1000
  resumed_at: 0
  return: -12.620016098022461
  p_fail_batch: 0.1728515625
  seconds: 1229.1
  eval_episodes: 20000
  eval_p_fail: 0.1532
finished: '2026-12-17T02:21:48Z'
wall_seconds: 1234.1
timesteps_done: 0
updates_done: 0
episodes_done: 0
best: null
final_eval:
  episodes: 100000
  failures: 15293
  p_fail: 0.15293
  ci95:
  - 0.15071256869008798
  - 0.1551740953878804
