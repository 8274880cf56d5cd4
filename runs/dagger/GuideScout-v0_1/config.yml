algo: rmaddpg
phase: dagger
command: python -m agents.rmaddpg.dagger --run-dir runs/dagger/GuideScout-v0_1 --snr-db
  -10 --steps-max 45 --seed 1 --iterations 12 --episodes 4096 --updates 500 --batch-size
  256 --eval-episodes 20000
env_id: effcomm/GuideScout-v0
env:
  height: 512
  width: 512
  k: 32.0
  steps_max: 45
  snr_db: -10.0
  reward_distance: after
  context: true
  snr_db_range: null
  observe_snr: false
seed: 1
dagger:
  teacher: hc-search
  iterations: 12
  episodes: 4096
  beta0: 1.0
  beta_decay: 0.5
  mixing: episode
  updates: 500
  batch_size: 256
  learning_rate: 0.001
  final_learning_rate: 0.0001
  max_grad_norm: 1.0
  max_episodes: 65536
dagger_stream: 6000001
eval_stream: 2000001
eval_episodes: 20000
provenance:
  commit: 751b5ca8a0669ecd31812f532876ce0ba3bce69e
  dirty: true
  dirty_files:
  - agents/callbacks.py
  - agents/train.py
  - agents/zoo_report.py
  - effcomm/arguments.py
  - effcomm/channel.py
  - effcomm/cli.py
  - effcomm/curves.py
  - effcomm/envs/config.py
  - effcomm/heuristics/binary.py
  - effcomm/torch_channel.py
summary:
  iteration: 12
  beta: 0.00048828125
  teacher_guide_fraction: 0.00048828125
  teacher_scout_fraction: 0.00048828125
  collected_p_fail: 0.99755859375
  dataset_episodes: 49152
  loss_fresh: 0.03126511262780705
  loss_fresh_guide: 0.003553269229890367
  loss_fresh_scout: 0.02771184339791668
  loss_batch: 0.035863470286130905
  loss_batch_guide: 0.004551646299660206
  loss_batch_scout: 0.031311824917793274
  updates: 6000
  seconds: 2956.3
  cpu_seconds: 1298.8
  eval_p_fail: 0.99755
  eval_mean_steps: 44.9588
