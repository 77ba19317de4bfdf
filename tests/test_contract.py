"""The env–policy contract: the torch form of each rule equals the contract's numpy form."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th

from envs import contract
from sb3_murppo.common.networks.action_rules import (
    apply_detection_hold,
    approach_heading,
    relative_move_index,
    relative_scan_index,
    scan_heading,
)


def random_batch(seed: int = 0, rows: int = 500, n_sectors: int = contract.N_HEADINGS):
    rng = np.random.default_rng(seed)
    obs = rng.random((rows, contract.OBS_SIZE)).astype(np.float32)
    obs[:, contract.OBS_DISTANCE] = np.where(rng.random(rows) < 0.5, contract.NOT_DETECTING,
                                             obs[:, contract.OBS_DISTANCE])
    obs[:, contract.OBS_SCAN] = rng.integers(0, contract.scan_actions(n_sectors), rows) / n_sectors
    actions = rng.integers(0, contract.action_nvec(n_sectors), size=(rows, 2))
    return obs, actions


@pytest.mark.parametrize("n_sectors", contract.SECTOR_COUNTS)
def test_torch_detection_hold_equals_the_contract(n_sectors):
    obs, actions = random_batch(n_sectors=n_sectors)
    expected = contract.apply_detection_hold(obs, actions, n_sectors)
    got = apply_detection_hold(th.as_tensor(obs), th.as_tensor(actions), n_sectors=n_sectors).numpy()
    np.testing.assert_array_equal(got, expected)
    for row in range(len(obs)):
        if contract.is_detecting(obs[row]):
            np.testing.assert_array_equal(expected[row], contract.held_action(obs[row], n_sectors))
    assert (scan_heading(th.as_tensor(obs), contract.OBS_SCAN, n_sectors).numpy()
            == [contract.scan_from_feature(v, n_sectors) for v in obs[:, contract.OBS_SCAN]]).all()


@pytest.mark.parametrize("n_sectors", contract.SECTOR_COUNTS)
def test_relative_scan_index_is_a_permutation_anchored_at_the_current_heading(n_sectors):
    obs, _ = random_batch(1, n_sectors=n_sectors)
    index = relative_scan_index(th.as_tensor(obs), n_sectors).numpy()
    assert (np.sort(index, axis=1) == np.arange(contract.scan_actions(n_sectors))).all()
    for row in range(len(obs)):
        current = max(contract.scan_from_feature(obs[row, contract.OBS_SCAN], n_sectors), 1)
        assert index[row, 0] == 0  # "off" stays "off"
        assert index[row, current] == 1  # turn by 0 keeps the heading
        assert index[row, contract.next_heading(current, 1, n_sectors)] == 2  # one sector counter-clockwise


def test_relative_move_index_is_a_permutation_anchored_at_the_nearest_key_area_centre():
    obs, _ = random_batch(2)
    centres, size = [(250.0, 300.0), (800.0, 700.0)], (1000.0, 800.0)
    index = relative_move_index(th.as_tensor(obs), th.tensor(centres), th.tensor(size)).numpy()
    reference = approach_heading(th.as_tensor(obs), th.tensor(centres), th.tensor(size)).numpy()
    assert (np.sort(index, axis=1) == np.arange(contract.N_MOVES)).all()
    for row in range(len(obs)):
        x, y = obs[row, contract.OBS_X] * size[0], obs[row, contract.OBS_Y] * size[1]
        cx, cy = min(centres, key=lambda c: np.hypot(c[0] - x, c[1] - y))
        towards = contract.heading_towards(cx - x, cy - y)  # the numpy rule the sweep policy flies by
        assert reference[row] == towards
        assert index[row, contract.HOVER] == 0  # "hover" stays "hover"
        assert index[row, towards] == 1  # offset 0 flies towards the centre
        assert index[row, contract.next_heading(towards)] == 2  # one sector counter-clockwise of it
    at_centre = th.zeros(1, contract.OBS_SIZE)
    at_centre[0, contract.OBS_X], at_centre[0, contract.OBS_Y] = 0.25, 0.375
    assert approach_heading(at_centre, th.tensor(centres), th.tensor(size)).item() == 1
