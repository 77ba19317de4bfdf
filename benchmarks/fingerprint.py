"""Fingerprints of trained parameters and of the env's physics, to show a refactor changes no bit.

    python benchmarks/fingerprint.py [--json PATH] [--extra KEY=VALUE ...]

For every algorithm and team size m in (3, 5) a tiny seeded run is trained on the ``easy``
scenario (short episodes) and the SHA-256 of its parameters (in ``state_dict`` order, raw
bytes) is printed; the env line hashes the observations, rewards and infos of 3 seeded
episodes of random actions on each preset. Run it before and after a change and compare
the lines: equal hashes mean bit-identical behaviour.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from sb3_murppo.scripts.help import command_parser

ALGOS = ("murppo", "ippo", "mappo", "maa2c")
TEAM_SIZES = (3, 5)


def model_fingerprint(algo: str, n_uavs: int, extra: dict | None = None) -> str:
    import torch as th

    import envs
    from sb3_murppo import ALGOS as CLASSES

    th.set_num_threads(1)
    env_kwargs = {"scenario": "easy", "max_steps": 20, "n_uavs": n_uavs, "track_sensing_table": False}
    venv = envs.make_vec_env(n_envs=2, seed=0, **env_kwargs)
    params = {"n_steps": 20, "batch_size": 20, "n_epochs": 2} if algo != "maa2c" else {"n_steps": 5}
    params.update(extra or {})
    model = CLASSES[algo]("MlpPolicy", venv, seed=0, **params)
    model.learn(6 * 2 * 20 * n_uavs)
    digest = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        digest.update(name.encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    venv.close()
    return digest.hexdigest()[:16]


def env_fingerprint() -> str:
    """The paper model's physics: the observations, rewards and one-emitter infos (``PAPER_INFO_KEYS``; the
    per-emitter keys, added with several emitters, repeat them) of seeded random episodes on the paper's presets."""
    import envs
    from envs.infos import PAPER_INFO_KEYS

    digest = hashlib.sha256()
    for scenario in ("paper", "easy", "hard"):
        env = envs.RadiationSearchEnv(scenario=scenario, track_sensing_table=True)
        rng = np.random.default_rng(0)
        for seed in range(3):
            observations, infos = env.reset(seed=seed)
            while env.agents:
                actions = {agent: rng.integers(0, 9, size=2) for agent in env.agents}
                observations, rewards, _, _, infos = env.step(actions)
                for agent in env.possible_agents:
                    digest.update(observations[agent].tobytes())
                    digest.update(np.float64(rewards.get(agent, 0.0)).tobytes())
                    digest.update(repr(sorted((k, v) for k, v in infos[agent].items()
                                              if k in PAPER_INFO_KEYS and k != "components")).encode())
            digest.update(env.sensing_table.tobytes())
    return digest.hexdigest()[:16]


def main(argv: list[str] | None = None) -> int:
    parser = command_parser(__doc__)
    parser.add_argument("--json", type=str, default=None, help="also write the fingerprints to this JSON file")
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    args = parser.parse_args(argv)
    prints = {"env": env_fingerprint()}
    print(f"env physics      {prints['env']}", flush=True)
    for algo in args.algos:
        for m in TEAM_SIZES:
            prints[f"{algo}_m{m}"] = model_fingerprint(algo, m)
            print(f"{algo:<7} m={m}      {prints[f'{algo}_m{m}']}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(prints, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
