# R-MADDPG hyperparameters, rl-zoo style: keyed by env id, `default` applies to all.
# `default` is this project's recipe (docs/rmaddpg.md, "Recipes"): Table I's networks and R-MADDPG settings,
# with the actors warm-started by back-propagation through the unrolled game (agents/rmaddpg/warmstart.py).
# In our measurements the paper's critic-gradient updates degraded a warm-started policy within a few hundred
# updates (docs/results/learners/rmaddpg-after-warm-start.md), so the recipe's R-MADDPG phase is off
# (n_timesteps: 0); the paper-faithful configuration is
# agents/hyperparams/rmaddpg_paper.yml (`--hyperparams-file agents/hyperparams/rmaddpg_paper.yml`).
default:
  n_timesteps: 0              # R-MADDPG env steps after the warm start (paper file: 2e6)
  n_envs: 32                  # parallel episodes (one VecEnv)
  learning_rate: 1.0e-3       # Table I; "lin_<start>_<end>" decays linearly over the run
  gamma: 0.99                 # Table I
  tau: 0.05                   # Table I
  batch_size: 1024            # Table I
  noise_decay: 1500           # Table I: ν, in episodes (Eq. 14)
  noise_scale: 1.0            # w ~ N(0, scale² e^(−episode/ν)); 1 in the paper
  noise_min: 0.0              # floor on the noise std; 0 in the paper
  buffer_size: 1_000_000
  learning_starts: 10_000
  train_freq: 1               # vector steps between updates
  gradient_steps: 2           # updates per vector step
  policy_delay: 2             # TD3's delay (1 in the paper)
  max_grad_norm: null
  actor_start: 0              # critic-only updates before the actors' first update
  target_policy_noise: 0.0    # TD3 target-policy smoothing (std); 0 in the paper
  target_noise_clip: 0.5
  policy_kwargs:
    net_arch: [64, 64]        # Table I: [64, 64, 64 (GRU cell)]
    gru_size: 64
  eval_freq: 32_000           # env steps between evaluations of p_fail
  eval_episodes: 20_000       # fixed evaluation set (its own stream, not the final evaluation's)
  checkpoint_freq: 320_000    # env steps between checkpoints
  final_eval_episodes: 100_000  # the final model on held-out episodes (stream seed + 3e6): final_eval.json
  warm_start:                 # agents.rmaddpg.warmstart.WarmStartOptions (updates 0: no warm start)
    updates: 2500
    batch_size: 256
    learning_rate: 1.0e-3
    final_learning_rate: 1.0e-4
    max_grad_norm: 1.0
    stages:                   # then 4x the batch at a 10x smaller step: each batch holds some rare slow episodes
      - {updates: 1500, batch_size: 1024, learning_rate: 1.0e-4, final_learning_rate: 1.0e-5, max_grad_norm: 1.0}
  warm_start_eval_every: 250  # warm-start updates between evaluations (warm_start_evaluations.csv)
  warm_start_keep: final      # final: the last update's actors; best: those of the best of those evaluations

effcomm/GuideScout-v0: {}

effcomm/GuideScoutNoContext-v0: {}

# One SNR-conditioned agent for all of Fig. 1: each episode's SNR is uniform on [−10, 5) dB and both
# agents observe it; the default recipe's warm start then draws the SNR per batch episode. No changes yet.
effcomm/GuideScoutSNR-v0: {}

effcomm/GuideScoutSmall-v0:
  n_timesteps: 60_000
  warm_start: {updates: 0}
  warm_start_eval_every: 0
  noise_decay: 300
  learning_starts: 2_000
  buffer_size: 200_000
  eval_freq: 6_400
  eval_episodes: 4_096
  checkpoint_freq: 32_000
  final_eval_episodes: 4_096
