# MURPPO in the paper's setting (hyperparams/murppo.yml) with the actor loss as it was before
# docs/model.md §9.4: the actor also learns from the actions the detection hold and the ε draws chose
# (actor_samples: executed), which leaves the trained team below its untrained self. Kept because
# docs/results.md and docs/learning.md report it; run it with
#   sb3-murppo compare --scenario paper --seeds 5 --archived --runs murppo-executed
# Train it: python train.py --algo murppo -conf hyperparams/archive/murppo-executed.yml --seed 0
default: &murppo_executed
  policy: MlpPolicy
  n_envs: 4
  n_timesteps: !!float 3e5
  env_kwargs:
    scenario: paper
    track_sensing_table: false
  learning_rate: !!float 1e-4
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 0.0
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 100
  n_epochs: 10
  max_grad_norm: 0.5
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.1
  exploration_decay: 0.99
  actor_samples: executed
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh)"

RadiationSearch-v0:
  <<: *murppo_executed
