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
seed: 0
hyperparams:
  n_timesteps: 4000000
  n_envs: 32
  learning_rate: lin_1e-3_1e-4
  gamma: 0.99
  tau: 0.05
  batch_size: 1024
  noise_decay: 3000
  noise_scale: 1.0
  noise_min: 0.0
  buffer_size: 1000000
  learning_starts: 10000
  train_freq: 1
  gradient_steps: 2
  policy_delay: 1
  max_grad_norm: null
  policy_kwargs:
    net_arch:
    - 64
    - 64
    gru_size: 64
  eval_freq: 64000
  eval_episodes: 20000
  checkpoint_freq: 320000
resume: null
train_stream_seed: 1000000
eval_stream_seed: 2000000
command: python -m agents.train --snr-db 0 --steps-max 45 --seed 0 --timesteps
  4000000 --n-envs 32 --threads 1 --hyperparams noise_decay=3000 learning_rate=lin_1e-3_1e-4
  eval_freq=64000 eval_episodes=20000
threads: 1
versions:
  python: 3.11.7
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  numpy: 2.4.6
started: '2026-12-13T13:20:33Z'
finished: '2026-12-13T14:59:22Z'
wall_seconds: 5929.4
timesteps_done: 2361440
updates_done: 146965
episodes_done: 100273
best: 0.0
