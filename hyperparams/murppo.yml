# MURPPO, Table 3 of Chen et al. (Drones 2025). n_timesteps counts per vec-env slot:
# 1000 episodes x T=100 steps x m=3 UAVs = 300000 (episodes are summed over the n_envs copies).
# The sensing table ST is only for pictures, so training turns it off (faster).
default: &murppo
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5
  env_kwargs: &paper_env
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 1e-4          # actor α
  critic_learning_rate: !!float 5e-4   # critic β
  gamma: 0.9
  gae_lambda: 0.0                      # TD(0) advantage, eq. (20)
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100                         # one episode per copy per rollout
  batch_size: 100                      # per UAV
  n_epochs: 10
  max_grad_norm: 0.5
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.1
  exploration_decay: 0.99
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

RadiationSearch-v0:
  <<: *murppo
