algo: rmaddpg
env_id: effcomm/GuideScout-v0
env:
  height: 512
  width: 512
  k: 32.0
  steps_max: 45
  snr_db: 5.0
  reward_distance: after
  context: true
  snr_db_range: null
  observe_snr: false
  channel: rayleigh
  fading: block
  csi: false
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
  eval_episodes: 20000
  checkpoint_freq: 320000
  final_eval_episodes: 100000
  warm_start:
    updates: 2500
    batch_size: 256
    learning_rate: 0.001
    final_learning_rate: 0.0001
    max_grad_norm: 1.0
    stages:
    - updates: 1500
      batch_size: 1024
      learning_rate: 0.0001
      final_learning_rate: 1.0e-05
      max_grad_norm: 1.0
  warm_start_eval_every: 250
  warm_start_keep: final
resume: null
init_from: null
budget: null
train_stream_seed: 1000001
train_stream_start: 0
eval_stream_seed: 2000001
heldout_stream_seed: 3000001
command: effcomm train --channel rayleigh --fading block --no-csi --snr-db 5 --steps-max
  45 --seed 1 --run-dir runs/zoo/rmaddpg/GuideScout-v0_32 --threads 1
threads: 1
device: cpu
commit: c14f283622d656326009758dad6267675ef3dc06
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
started: '2026-12-24T08:04:57Z'
warm_start:
  updates: 4000
  resumed_at: 0
  return: -51.90155029296875
  p_fail_batch: 0.9970703125
  batch_size: 1024
  learning_rate: 9.999999999999999e-06
  grad_norm: 4185.3984375
  skipped: 0
  seconds: 5328.6
  eval_episodes: 20000
  eval_p_fail: 0.9967
finished: '2026-12-24T09:33:52Z'
wall_seconds: 5334.9
timesteps_done: 0
timesteps_per_second: 0.0
cpu_seconds: 1655.5
timesteps_per_cpu_second: 0.0
updates_done: 0
episodes_done: 0
best: null
final_eval:
  episodes: 100000
  failures: 99626
  p_fail: 0.99626
  ci95:
  - 0.995862134881156
  - 0.9966197393363432
