# The paper-faithful R-MADDPG (Table I), rl-zoo style: keyed by env id, `default` applies to all.
# Select it with `--hyperparams-file agents/hyperparams/rmaddpg_paper.yml`. `default` is Table I (lr, γ, τ,
# batch size, ν, network shapes) with no warm start; the rest (buffer, parallel episodes, updates per step,
# evaluation) is not given by the paper and is this project's choice.
default:
  n_timesteps: 2_000_000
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
  policy_delay: 1
  max_grad_norm: null
  actor_start: 0              # critic-only updates before the actors' first update
  target_policy_noise: 0.0    # TD3 target-policy smoothing (std); 0 in the paper
  target_noise_clip: 0.5
  policy_kwargs:
    net_arch: [64, 64]        # Table I: [64, 64, 64 (GRU cell)]
    gru_size: 64
    optimizer_kwargs: {}      # Adam's per-tensor loop as before (the default recipe uses fused Adam)
  eval_freq: 32_000           # env steps between evaluations of p_fail
  eval_episodes: 5_000        # fixed evaluation set (its own stream, not the final evaluation's)
  checkpoint_freq: 320_000    # env steps between checkpoints
  final_eval_episodes: 100_000  # the final model on held-out episodes (stream seed + 3e6): final_eval.json
  warm_start: {updates: 0}    # agents.rmaddpg.warmstart.WarmStartOptions; 0 updates: no warm start
  warm_start_eval_every: 0

effcomm/GuideScout-v0: {}

effcomm/GuideScoutNoContext-v0: {}

effcomm/GuideScoutSmall-v0:
  n_timesteps: 60_000
  noise_decay: 300
  learning_starts: 2_000
  buffer_size: 200_000
  eval_freq: 6_400
  eval_episodes: 4_096
  checkpoint_freq: 32_000
  final_eval_episodes: 4_096
