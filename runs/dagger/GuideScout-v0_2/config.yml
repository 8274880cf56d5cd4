algo: rmaddpg
phase: dagger
command: python -m agents.rmaddpg.dagger --run-dir runs/dagger/GuideScout-v0_2 --snr-db
  -6 --steps-max 45 --seed 1 --iterations 12 --episodes 4096 --updates 500 --batch-size
  256 --eval-episodes 20000
env_id: effcomm/GuideScout-v0
env:
  height: 512
  width: 512
  k: 32.0
  steps_max: 45
  snr_db: -6.0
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
  collected_p_fail: 0.99560546875
  dataset_episodes: 49152
  loss_fresh: 0.04222512836022366
  loss_fresh_guide: 0.003045795155119788
  loss_fresh_scout: 0.03917933320510387
  loss_batch: 0.047766342759132385
  loss_batch_guide: 0.0037336666136980057
  loss_batch_scout: 0.04403267800807953
  updates: 6000
  seconds: 2949.8
  cpu_seconds: 1294.3
  eval_p_fail: 0.99505
  eval_mean_steps: 44.9479
