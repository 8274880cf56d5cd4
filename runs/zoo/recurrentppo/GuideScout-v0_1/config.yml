algo: recurrentppo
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
seed: 0
hyperparams:
  n_timesteps: 12000000
  n_envs: 128
  normalize_reward: true
  n_steps: 90
  batch_size: 2880
  n_epochs: 5
  learning_rate: 0.0003
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: null
  normalize_advantage: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: null
  policy_kwargs:
    role_lstm_size: 64
    net_arch:
      pi:
      - 64
      vf:
      - 64
    log_std_init: -1.0
  eval_freq: 576000
  eval_episodes: 20000
  checkpoint_freq: 2880000
  final_eval_episodes: 100000
face: agents.recurrentppo.env.TurnTakingVecEnv (a timestep is one turn; a game step
  is two)
train_stream_seed: 1000000
eval_stream_seed: 2000000
heldout_stream_seed: 3000000
command: python -m agents.train --algo recurrentppo --seed 0 --snr-db 0 --steps-max
  45 --run-dir runs/zoo/recurrentppo/GuideScout-v0_1 --threads 1
threads: 1
device: cpu
commit: 6172a4025271f4b7a13887e808979f30ec2e815a
dirty: false
dirty_files: []
versions:
  python: 3.11.7
  torch: 2.13.0+cpu
  stable_baselines3: 2.9.2
  sb3_contrib: 2.9.2
  numpy: 2.4.6
started: '2026-12-16T21:49:01Z'
finished: '2026-12-16T23:21:00Z'
wall_seconds: 5518.6
timesteps_done: 12003840
timesteps_per_second: 2175.2
cpu_seconds: 5034.5
timesteps_per_cpu_second: 2384.3
updates_done: 5210
episodes_started: 145539
best: 0.49245
final_eval:
  episodes: 100000
  failures: 48896
  p_fail: 0.48896
  ci95:
  - 0.4858622639051133
  - 0.49205858425641263
  seconds: 41.61788356400211
