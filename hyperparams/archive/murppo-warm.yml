# Archived: MURPPO with a warm start (docs/model.md §9.4-9.6), the learned configuration before
# hyperparams/learned/murppo.yml, kept because docs/results.md reports it (reinforcement learning after
# the clone keeps but does not improve it). Measured with
#   sb3-murppo compare --scenario <preset> --seeds 5 --archived --runs murppo-warm
# Train it: python train.py --algo murppo -conf hyperparams/archive/murppo-warm.yml --seed 0
# Warm start: every UAV's actor cloned from the sweep policy and its critic fitted to the sweep's
# returns; then PPO with a small actor step, no entropy bonus and no epsilon-greedy (the actor learns
# only from its own draws, docs/model.md §9.4). The scan branch scores turns (relative_scan).
default: &murppo_warm
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5            # 1000 episodes x T=100 x m=3
  env_kwargs:
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 3e-5         # actor; 1e-4 drifted away from the warm start (docs/learning.md)
  critic_learning_rate: !!float 5e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 1.0
  n_steps: 100
  batch_size: 100
  n_epochs: 10
  max_grad_norm: 0.5
  epsilon_greedy: false
  warm_start:
    teacher: sweep
    episodes: 300
    gradient_steps: 3000
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True)"

RadiationSearch-v0:
  <<: *murppo_warm
