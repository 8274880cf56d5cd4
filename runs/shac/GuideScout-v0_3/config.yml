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
seed: 2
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
init_from: runs/zoo/rmaddpg/GuideScout-v0_6/final_model.zip
budget: null
train_stream_seed: 1000002
train_stream_start: 0
eval_stream_seed: 2000002
heldout_stream_seed: 3000002
command: effcomm train --init-from runs/zoo/rmaddpg/GuideScout-v0_6/final_model.zip
  --hyperparams-file agents/hyperparams/rmaddpg_shac.yml --snr-db 0 --steps-max 45
  --seed 2 --run-dir runs/shac/GuideScout-v0_3 --threads 1
threads: 1
device: cpu
commit: 0e51f1d24a0e6af7f260a9c48b64fa708b1c04a3
dirty: true
dirty_files:
- agents/rmaddpg/inference.py
- agents/train.py
- effcomm/cli.py
- effcomm/evaluation.py
- effcomm/runner.py
hardware:
  cpu: AMD EPYC
  cores: 2
  machine: x86_64
versions:
  python: 3.11.7
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  numpy: 2.4.6
started: '2026-12-23T21:12:42Z'
shac:
  updates: 4000
  objective: 0.24523353576660156
  window_reward: -0.02247144654393196
  episodes_ended: 912
  p_fail_batch: 0.0
  learning_rate: 9.999999999999999e-06
  grad_norm: 0.43668660521507263
  value_loss: 2.253131628036499
  value_loss_last: 2.150294303894043
  target_mean: 5.127232551574707
  resumed_at: 0
  seconds: 2847.0
  eval_episodes: 50000
  deployed: online
  eval_p_fail_online: 6.0e-05
  eval_p_fail_averaged: 0.00016
finished: '2026-12-23T22:00:15Z'
wall_seconds: 2853.0
timesteps_done: 0
timesteps_per_second: 0.0
cpu_seconds: 2559.3
timesteps_per_cpu_second: 0.0
updates_done: 0
episodes_done: 0
best: null
final_eval:
  episodes: 100000
  failures: 10
  p_fail: 0.0001
  ci95:
  - 5.4320734509630915e-05
  - 0.00018408469545089215
