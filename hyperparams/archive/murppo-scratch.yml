# Archived: the first learned MURPPO, from scratch (no warm start; docs/model.md §7.2, §9.3-9.5),
# superseded by hyperparams/learned/murppo.yml and kept because docs/results.md and docs/learning.md
# report it (and tests/test_cli.py trains it). Measured with
#   sb3-murppo compare --scenario <preset> --seeds 5 --archived --runs murppo-scratch
# Train it: python train.py --algo murppo -conf hyperparams/archive/murppo-scratch.yml --seed 0
default: &murppo_scratch
  policy: MlpPolicy
  n_envs: 16                          # 1600 samples per UAV per update: less noisy advantages
  n_timesteps: !!float 9e5            # 3000 episodes x T=100 x m=3
  env_kwargs:
    scenario: paper
    track_sensing_table: false
    approach_shaping: 10.0            # docs/model.md §7.2: flying towards the key area pays at once
    shaping_gamma: 1.0                # a plain difference of the potential (measured better than 0.9)
  learning_rate: !!float 3e-4         # actor
  critic_learning_rate: !!float 5e-4
  gamma: 0.9
  gae_lambda: 0.0
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 400
  n_epochs: 10
  max_grad_norm: 0.5
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.1
  exploration_decay: 0.99
  epsilon_breaks_hold: false          # ε never breaks a detection hold
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True)"

RadiationSearch-v0:
  <<: *murppo_scratch
