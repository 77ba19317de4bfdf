"""The centralized critic of the MAPPO and MAA2C baselines (docs/model.md §10): policy, team-step minibatches,
shared training set-up."""
