"""The world on a torch device: the same model as the numpy world (``envs.arrays``), checked on the CPU.

Both draw from each copy's numpy generator, so the episodes are the same: the same detections, localizations,
collisions and episode ends. The floats may differ in the last place where torch's kernels round differently from
numpy's (exp, log10, atan2), and a noisy trilateration then by micrometres.
"""

import numpy as np
import pytest
import torch

import envs
from envs.arrays import TorchNamespace, namespace, to_numpy
from envs.geometry import TrilaterationMemo, trilaterate_batch
from envs.infos import StepInfos
from envs.world import World

CASES = {
    "paper": {"scenario": "paper"},
    "easy": {"scenario": "easy"},
    "hard": {"scenario": "hard"},
    "multi": {"scenario": "multi"},
    "learned options, 16 sectors": {"scenario": "paper", "scan_memory": 0.97, "approach_shaping": 30.0,
                                    "shaping_gamma": 1.0, "team_coverage": 0.9, "n_sectors": 16,
                                    "team_bearing": True},
    "multi, team bearing": {"scenario": "multi", "team_bearing": True},
}


def _same_info(expected, value) -> bool:
    """Equal info values: floats to 1e-6 + 1e-9 relative (as :func:`_close`), everything else exactly, through
    dicts, lists and tuples."""
    if isinstance(expected, float) and isinstance(value, float):
        return abs(expected - value) <= 1e-6 + 1e-9 * abs(expected)
    if isinstance(expected, dict):
        return expected.keys() == value.keys() and all(_same_info(expected[k], value[k]) for k in expected)
    if isinstance(expected, (list, tuple)):
        return (type(expected) is type(value) and len(expected) == len(value)
                and all(_same_info(a, b) for a, b in zip(expected, value)))
    return type(expected) is type(value) and expected == value


def _close(numpy_value, torch_value, what):
    torch_value = to_numpy(torch_value)
    assert torch_value.dtype == numpy_value.dtype, what
    if numpy_value.dtype.kind in "biu":
        assert np.array_equal(numpy_value, torch_value), what
    else:
        # float64: ranges and readings to 1e-9 relative; the Gauss-Newton estimate of a noisy problem may stop at
        # a different backtracking step after a last-place difference, so metres agree to 1e-6
        tolerance = 1e-6 if numpy_value.dtype == np.float32 else 1e-9
        np.testing.assert_allclose(torch_value, numpy_value, rtol=tolerance, atol=1e-6, equal_nan=True, err_msg=what)


@pytest.mark.parametrize("case", list(CASES))
def test_the_torch_world_plays_the_numpy_worlds_episodes(case):
    config = envs.make_config(track_sensing_table=False, **CASES[case])
    n_copies = 5
    reference, on_torch = World(config, n_copies), World(config, n_copies, device="cpu")
    for world in (reference, on_torch):
        world.seed(list(range(40, 40 + n_copies)))
        world.reset()
    rng = np.random.default_rng(3)
    localized_steps = 0
    for step in range(260):  # two episodes and a half, with resets in the middle of the arrays
        moves = rng.integers(0, 9, size=(n_copies, config.n_uavs))
        scans = rng.integers(0, config.n_sectors + 1, size=(n_copies, config.n_uavs))
        if step % 3 == 0:  # hovering teams too: the trilateration memo answers again
            moves[:] = 0
        if step % 4 != 1:  # every UAV's beam on the (first) emitter: teams that localize
            bearing = np.arctan2(reference.sources[:, None, 0, 1] - reference.y,
                                 reference.sources[:, None, 0, 0] - reference.x)
            scans = np.round(bearing / (2 * np.pi / config.n_sectors)).astype(np.int64) % config.n_sectors + 1
        expected, result = reference.step(moves, scans), on_torch.step(moves, scans)
        _close(expected.rewards, result.rewards, f"rewards at step {step}")
        _close(expected.truncated, result.truncated, f"ends at step {step}")
        _close(reference.observations(), on_torch.observations(), f"observations at step {step}")
        for name in ("x", "y", "detected", "collided", "localized", "localized_sources", "team_estimate",
                     "errors", "sources", "n_detecting", "first_localized_step"):
            _close(getattr(reference, name), getattr(on_torch, name), f"{name} at step {step}")
        localized_steps += int(reference.localized.sum())
        finished = np.flatnonzero(expected.truncated)
        if len(finished):
            reference.reset(finished)
            on_torch.reset(finished)
    numpy_infos, torch_infos = StepInfos(reference), StepInfos(on_torch)
    for copy in range(n_copies):
        for agent in range(config.n_uavs):
            assert _same_info(numpy_infos.uav_info(copy, agent), torch_infos.uav_info(copy, agent))
    assert localized_steps > 0  # the comparison covered trilaterations


def test_a_torch_vec_env_hands_sb3_the_numpy_env_s_arrays():
    kwargs = {"scenario": "hard", "n_envs": 3, "seed": 7, "track_sensing_table": False}
    reference, on_torch = envs.make_vec_env(**kwargs), envs.make_vec_env(world_device="cpu", **kwargs)
    assert on_torch.unwrapped.world.xp is namespace(torch.zeros(1))
    np.testing.assert_array_equal(on_torch.reset(), reference.reset())
    rng = np.random.default_rng(0)
    for _ in range(120):
        actions = rng.integers(0, 9, size=(reference.num_envs, 2))
        expected, result = reference.step(actions), on_torch.step(actions)
        for numpy_value, torch_value in zip(expected[:3], result[:3]):
            assert isinstance(torch_value, np.ndarray) and torch_value.dtype == numpy_value.dtype
            np.testing.assert_allclose(torch_value, numpy_value, rtol=1e-6, atol=1e-6)
        for numpy_info, torch_info in zip(expected[3], result[3]):
            assert torch_info.keys() == numpy_info.keys()
            assert torch_info["detected"] == numpy_info["detected"]
            assert torch_info["episode_localization_rate"] == numpy_info["episode_localization_rate"]


def test_the_namespace_speaks_numpy_in_float64():
    xp = TorchNamespace.on(torch.device("cpu"))
    assert xp.full((2,), np.nan).dtype == torch.float64 and xp.zeros(3).dtype == torch.float64
    assert xp.where(torch.tensor([True, False]), 1.5, -1.0).tolist() == [1.5, -1.0]
    assert xp.where(torch.tensor([True]), 1.5, -1.0).dtype == torch.float64
    values = torch.tensor([[np.nan, 2.0, 1.0], [np.nan, np.nan, np.nan]], dtype=torch.float64)
    expected = np.fmin.reduce(values.numpy(), axis=-1)
    np.testing.assert_array_equal(xp.fmin_reduce(values, -1).numpy(), expected)
    assert xp.argmax(torch.tensor([[False, True, True]]), axis=1).tolist() == [1]  # the first, as numpy's
    assert namespace(1.0, np.zeros(2)) is np


def test_the_memo_on_torch_answers_as_the_numpy_batch():
    rng = np.random.default_rng(2)
    positions, distances = rng.uniform(0, 1000, size=(4, 3, 2)), rng.uniform(50, 150, size=(4, 3))
    used = np.ones((4, 3), dtype=bool)
    bounds = ((0.0, 0.0), (1000.0, 1000.0))
    xp = TorchNamespace.on(torch.device("cpu"))
    memo = TrilaterationMemo(4, 3, 5, 1e3, bounds, xp)
    rows = torch.arange(4)
    for _ in range(2):
        estimate, degenerate = memo.solve(rows, torch.as_tensor(positions), torch.as_tensor(distances),
                                          torch.as_tensor(used))
    expected = trilaterate_batch(positions, distances, used, 5, 1e3, bounds)
    np.testing.assert_allclose(estimate.numpy(), expected.estimate, rtol=1e-12)
    assert np.array_equal(degenerate.numpy(), expected.degenerate) and memo.solved == 4
