"""Procedural city: axis-aligned rectangular blocks (docs/model.md §1), or a user mask file."""

from __future__ import annotations

import warnings

import numpy as np

from envs.config import RadiationSearchConfig, key_area_mask, load_obstacle_mask


def generate_city(config: RadiationSearchConfig) -> np.ndarray:
    """Bool (Y, X) obstacle mask for ``config``: the mask file, or seeded random blocks.

    Blocks are drawn with ``city_seed`` until ``obstacle_density`` of the map is covered;
    key areas are cleared afterwards so no obstacle lies inside one (docs/model.md §1). One slice
    assignment per block: a few hundred at most, run once per environment. A density the key areas leave
    no room for is refused by the config (:meth:`RadiationSearchConfig.validate`); one the draws give up on
    (100 000 blocks) is a warning naming the density reached.
    """
    shape = (config.map_height, config.map_width)
    if config.obstacle_mask is not None:
        mask = load_obstacle_mask(config.obstacle_mask, shape)
    else:
        mask = np.zeros(shape, dtype=bool)
        if config.obstacle_density > 0:
            rng = np.random.default_rng(config.city_seed)
            target = config.obstacle_density * mask.size
            keep_out = key_area_mask(config)
            lo, hi = config.block_size
            covered = 0
            for _ in range(100_000):
                if covered >= target:
                    break
                w, h = rng.integers(lo, hi + 1, size=2)
                c = int(rng.integers(0, max(config.map_width - w, 0) + 1))
                r = int(rng.integers(0, max(config.map_height - h, 0) + 1))
                block = (slice(r, r + h), slice(c, c + w))
                if keep_out[block].any():
                    continue
                covered += int((~mask[block]).sum())
                mask[block] = True
            else:  # the draws gave up short of the target
                if covered < target:
                    warnings.warn(f"RadiationSearchConfig.obstacle_density={config.obstacle_density}: the city "
                                  f"covers only {covered / mask.size:.4g} of the map (blocks of "
                                  f"block_size={config.block_size} seldom fit between the key areas)", stacklevel=2)
    mask = mask.copy()
    mask[key_area_mask(config)] = False
    return mask
