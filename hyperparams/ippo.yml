# IPPO: MURPPO's networks and budget with the standard PPO loss (one joint ratio), no
# epsilon-greedy, no detection hold, one learning rate (the actor's alpha for both nets).
default: &ippo
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5
  env_kwargs:
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 1e-4
  gamma: 0.9
  gae_lambda: 0.0
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 100
  n_epochs: 10
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

RadiationSearch-v0:
  <<: *ippo
