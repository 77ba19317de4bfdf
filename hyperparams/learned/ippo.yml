# IPPO, learned configuration: IPPO's loss (one joint ratio, no ε-greedy, no detection hold, one learning
# rate) with the learning options of hyperparams/learned/murppo.yml: scan memory, relative scan and move,
# approach shaping, bigger batches (README "Configurations"; docs/model.md §6, §7.2, §9.5).
# Measured against hyperparams/ippo.yml (the paper's setting) with
#   python -m sb3_murppo.experiments.probe_learning --algo ippo --config hyperparams/learned/ippo.yml --episodes 3000
# Train it: python train.py --algo ippo -conf hyperparams/learned/ippo.yml --seed 0
default: &ippo_learned
  policy: MlpPolicy
  n_envs: 16                          # 1600 samples per UAV per update: less noisy advantages
  n_timesteps: !!float 9e5            # 3000 episodes x T=100 x m=3
  env_kwargs:
    scenario: paper
    track_sensing_table: false
    scan_memory: 0.97                 # docs/model.md §6: 8 traces of what this UAV scanned (a replay needs it)
    approach_shaping: 30.0            # docs/model.md §7.2: flying towards the key area pays at once
    shaping_gamma: 1.0                # a plain difference of the potential
  learning_rate: !!float 3e-4
  gamma: 0.9
  gae_lambda: 0.0
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 1.0
  n_steps: 100
  batch_size: 400
  n_epochs: 10
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, relative_scan=True, relative_move=True)"

RadiationSearch-v0:
  <<: *ippo_learned
