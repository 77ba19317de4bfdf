"""A tiny multi-agent vector env whose answer is known (SB3's IdentityEnv, for teams).

Slots are ``copy * m + agent`` as in ``envs.make_vec_env``. Each step every slot sees a
random observation with a context bit; UAV i earns 0.5 for move ``(i + 1 + 4c) % 9`` and
0.5 for scan ``(2i + 1 + 3c) % 9`` where ``c`` is the context. Obs index 2 is held at 1.0
(no "detection"), so the detection hold never fires. Episodes last ``episode_length``.

With ``memory_cue=True`` the context is drawn once per episode and slot and shown only on the
episode's first observation (obs index 0 is 0.5 afterwards): the later targets can be known only
by remembering it, so a feedforward policy is right on half of them at best, a recurrent one on all.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecMonitor


class TeamIdentityVecEnv(VecEnv):
    def __init__(self, n_uavs: int = 3, n_copies: int = 2, episode_length: int = 10, obs_size: int = 9,
                 seed: int = 0, memory_cue: bool = False):
        self.n_uavs, self.n_copies, self.episode_length = n_uavs, n_copies, episode_length
        self.memory_cue = memory_cue
        self.render_mode = None
        super().__init__(n_uavs * n_copies, spaces.Box(0.0, 1.0, (obs_size,), np.float32),
                         spaces.MultiDiscrete([9, 9]))
        self.agent_index = np.tile(np.arange(n_uavs), n_copies)
        self.rng = np.random.default_rng(seed)
        self.t = 0

    def targets(self, obs: np.ndarray) -> np.ndarray:
        context = self.context if self.memory_cue else (obs[:, 0] > 0.5).astype(int)
        agents = self.agent_index
        return np.stack([(agents + 1 + 4 * context) % 9, (2 * agents + 1 + 3 * context) % 9], axis=1)

    def _observe(self) -> np.ndarray:
        obs = self.rng.random((self.num_envs, self.observation_space.shape[0]), dtype=np.float32)
        obs[:, 2] = 1.0
        obs[:, 3] = 0.0
        if self.memory_cue:
            if self.t == 0:
                self.context = self.rng.integers(0, 2, self.num_envs)
                obs[:, 0] = self.context
            else:
                obs[:, 0] = 0.5
        return obs

    def seed(self, seed=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        return [seed] * self.num_envs

    def reset(self):
        self.t = 0
        self._obs = self._observe()
        return self._obs.copy()

    def step_async(self, actions):
        self._actions = np.asarray(actions)

    def step_wait(self):
        target = self.targets(self._obs)
        rewards = 0.5 * (self._actions[:, 0] == target[:, 0]) + 0.5 * (self._actions[:, 1] == target[:, 1])
        self.t += 1
        done = self.t >= self.episode_length
        dones = np.full(self.num_envs, done)
        infos = [{} for _ in range(self.num_envs)]
        self._obs = self._observe()
        if done:
            for i in range(self.num_envs):
                infos[i]["terminal_observation"] = self._obs[i].copy()
                infos[i]["TimeLimit.truncated"] = True
            self.t = 0
            self._obs = self._observe()
        return self._obs.copy(), rewards.astype(np.float32), dones, infos

    def close(self):
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self, method_name)(*args, **kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False for _ in self._get_indices(indices)]


def make_identity_env(**kwargs) -> VecMonitor:
    return VecMonitor(TeamIdentityVecEnv(**kwargs))
