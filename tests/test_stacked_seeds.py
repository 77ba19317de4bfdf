"""Seeds stacked in one process (sb3_murppo.common.learning.stacked_seeds): each seed is its lone run."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest
import torch as th

import envs
from sb3_murppo import IPPO, MAA2C, MAPPO, MURPPO
from sb3_murppo.common.learning.stacked_seeds import RunSlicedAdam, StackedSeeds, train_stacked_seeds
from tests.conftest import ROOT, TINY_ENV

TINY = {"n_steps": 20, "batch_size": 20, "n_epochs": 2}  # two minibatches per UAV per epoch


def lone_run(algorithm, seed: int, timesteps: int, env_kwargs=None, **hyperparams):
    env_kwargs = {**TINY_ENV, **(env_kwargs or {})}
    model = algorithm("MlpPolicy", envs.make_vec_env(n_envs=2, seed=seed, **env_kwargs), seed=seed,
                      **{**TINY, **hyperparams})
    return model.learn(timesteps)


def assert_same_run(lone, stacked) -> None:
    lone_state, stacked_state = lone.policy.state_dict(), stacked.policy.state_dict()
    assert lone_state.keys() == stacked_state.keys()
    for name in lone_state:
        assert th.equal(lone_state[name], stacked_state[name]), name
    lone_optimizer, stacked_optimizer = lone.policy.optimizer.state_dict(), stacked.policy.optimizer.state_dict()
    for index, state in lone_optimizer["state"].items():
        for key, value in state.items():
            assert th.equal(value, stacked_optimizer["state"][index][key]), (index, key)
    assert (lone.num_timesteps, lone._n_updates, lone.exploration_rate) == (
        stacked.num_timesteps, stacked._n_updates, stacked.exploration_rate)
    assert lone.team_stats.history == stacked.team_stats.history


@pytest.mark.parametrize("algorithm, scenario", [(MURPPO, "paper"), (MURPPO, "hard"), (IPPO, "easy")],
                         ids=["murppo-paper", "murppo-hard", "ippo-easy"])
def test_a_stacked_seed_is_its_lone_run_bit_for_bit(algorithm, scenario):
    """Parameters, Adam's state, counters and every episode's figures, for each seed of the stack."""
    seeds, timesteps = [0, 1, 2], 360  # three rollouts and updates
    models = train_stacked_seeds(algorithm, seeds, timesteps, n_envs=2, env_kwargs={**TINY_ENV, "scenario": scenario},
                                 **TINY)
    for seed, stacked in zip(seeds, models):
        assert_same_run(lone_run(algorithm, seed, timesteps, {"scenario": scenario}), stacked)


@pytest.mark.parametrize("env_kwargs, hyperparams, seeds", [
    ({"scenario": "paper", "n_uavs": 2, "city_seed": 12345}, {}, [3, 8]),
    ({"scenario": "multi", "n_uavs": 1, "city_seed": 0}, {"batch_size": 10}, [946, 852]),
], ids=["team-of-2", "team-of-1-minibatch-10"])
def test_a_stacked_seed_is_its_lone_run_in_team_and_minibatch_sizes_the_other_tests_leave_out(env_kwargs, hyperparams,
                                                                                              seeds):
    """Two stacks a sweep over team sizes, scenarios and minibatch sizes found apart from their lone runs in
    the last bit: a (4, 1, 9) bias whose whole-tensor Adam step a single probe set passed by chance, and a
    run's (1, 10, 9) gradient that MKL multiplied otherwise 360 bytes into the stack's gradient than in a
    tensor of its own (per_uav.PROBE_ROUNDS, per_uav.product_by_runs)."""
    models = train_stacked_seeds(IPPO, seeds, 80, n_envs=2, env_kwargs={**TINY_ENV, **env_kwargs},
                                 **{**TINY, **hyperparams})
    for seed, stacked in zip(seeds, models):
        assert_same_run(lone_run(IPPO, seed, 80, env_kwargs, **hyperparams), stacked)


def test_a_product_by_runs_gives_each_run_the_floats_of_its_own_tensors():
    """Forward and backward, each run's rows of ``product_by_runs`` are the lone product of that run's rows
    copied into tensors of their own, though the stack's rows start at offsets a new tensor's data never has
    (a (2, 10, 9) output: run 1's gradient 360 bytes in, which MKL multiplies otherwise with two threads)."""
    threads = th.get_num_threads()
    th.set_num_threads(2)  # a library user's default on two cores; the tests run with one (conftest)
    try:
        check_products_by_runs()
    finally:
        th.set_num_threads(threads)


def check_products_by_runs() -> None:
    from sb3_murppo.common.networks.per_uav import product_by_runs

    generator = th.Generator().manual_seed(0)
    for batch, inputs, outputs in [(10, 64, 9), (20, 64, 9), (7, 24, 64), (10, 9, 64)]:
        tensors = [th.randn(shape, generator=generator) for shape in ((2, 1, outputs), (2, batch, inputs),
                                                                       (2, inputs, outputs))]
        output_gradient = th.randn(2, batch, outputs, generator=generator)
        stacked = [tensor.clone().requires_grad_() for tensor in tensors]
        product = product_by_runs(*stacked, (1, 1))
        product.backward(output_gradient)
        for run in range(2):
            lone = [tensor[run:run + 1].clone().requires_grad_() for tensor in tensors]
            lone_product = th.baddbmm(*lone)
            lone_product.backward(output_gradient[run:run + 1].clone())
            assert th.equal(product[run:run + 1], lone_product), (batch, inputs, outputs, run)
            for stacked_leaf, lone_leaf in zip(stacked, lone):
                assert th.equal(stacked_leaf.grad[run:run + 1], lone_leaf.grad), (batch, inputs, outputs, run)


def test_a_products_probe_answers_for_one_thread_count_and_one_alignment(monkeypatch):
    """MKL splits a product by torch's thread count and rounds by where its operands start: a probe's answer
    is kept for the layout it was found on, and asked again for another."""
    from sb3_murppo.common.networks import per_uav

    monkeypatch.setattr(per_uav, "_ONE_PRODUCT_IS_EXACT", {})
    threads = th.get_num_threads()
    bias, x, weight = th.zeros(4, 1, 9), th.zeros(4, 10, 64), th.zeros(4, 64, 9)
    try:
        for count in (1, 2):
            th.set_num_threads(count)
            per_uav.one_product_is_exact(bias, x, weight, (2, 2))
    finally:
        th.set_num_threads(threads)
    shifted = th.zeros(4 * 10 * 64 + 1)[1:].view(4, 10, 64)  # 4 bytes past an aligned start
    per_uav.one_product_is_exact(bias, shifted, weight, (2, 2))
    keys = list(per_uav._ONE_PRODUCT_IS_EXACT)
    assert len(keys) == 3 and {key[1][-1] for key in keys} == {1, 2} and {key[1][-2] for key in keys} == {0, 4}


def test_the_adam_probe_tries_sets_enough_to_find_a_kernel_that_parts_only_for_some_numbers(monkeypatch):
    """A kernel that rounds a whole stacked tensor otherwise only where its gradient's first number is above 1
    (one set of random numbers in six): one set can miss it, the probe's PROBE_ROUNDS sets do not."""
    import torch.optim.adam as torch_adam

    from sb3_murppo.common.learning import stacked_seeds
    from sb3_murppo.common.networks import per_uav

    real_adam = torch_adam.adam

    def rounding_for_some_numbers(params, grads, *args, **kwargs):
        real_adam(params, grads, *args, **kwargs)
        with th.no_grad():
            for tensor, gradient in zip(params, grads):
                if tensor.shape[0] == 6 and gradient.flatten()[0] > 1.0:
                    tensor.mul_(1.001)

    monkeypatch.setattr(torch_adam, "adam", rounding_for_some_numbers)
    rows, settings = [slice(0, 3), slice(3, 6)], {"lr": 1e-2, "eps": 1e-5, "fused": True}
    group = {**th.optim.Adam([th.zeros(1, requires_grad=True)], **settings).param_groups[0]}
    monkeypatch.setattr(stacked_seeds, "_WHOLE_STEP_IS_EXACT", {})
    assert stacked_seeds.whole_step_is_exact(th.zeros(6, 1, 8), rows, group) is False
    monkeypatch.setattr(stacked_seeds, "_WHOLE_STEP_IS_EXACT", {})
    monkeypatch.setattr(stacked_seeds, "PROBE_ROUNDS", 1)
    monkeypatch.setattr(per_uav, "PROBE_ROUNDS", 1)
    assert stacked_seeds.whole_step_is_exact(th.zeros(6, 1, 8), rows, group) is True  # the first set misses it


@pytest.mark.parametrize("optimizer_kwargs", [{"fused": False, "foreach": True}, {"fused": False, "foreach": False}],
                         ids=["foreach", "one-tensor-at-a-time"])
def test_every_adam_kernel_steps_a_stacked_seed_as_its_lone_run(optimizer_kwargs):
    """The stack steps every run's slices in one Adam call: each of Adam's kernels (fused, the default, is
    the test above) must take each slice on its own."""
    kwargs = {"policy_kwargs": {"optimizer_kwargs": {"eps": 1e-5, **optimizer_kwargs}}}
    models = train_stacked_seeds(IPPO, [0, 3], 240, n_envs=2, env_kwargs=TINY_ENV, **TINY, **kwargs)
    for seed, stacked in zip([0, 3], models):
        assert stacked.policy.optimizer.defaults["fused"] is optimizer_kwargs["fused"]
        assert_same_run(lone_run(IPPO, seed, 240, **kwargs), stacked)


def assert_adam_steps_each_run_as_its_own(optimizer, lone_optimizers, stacked, lone, rows, generator, steps,
                                          reload_at=None) -> None:
    """Step the stack's optimizer and each run's lone optimizer on the same random gradients: after every
    step, each run's rows of the stacked tensors and of their moments are its lone tensors'."""
    for step in range(steps):
        if step == reload_at:
            optimizer.load_state_dict(copy.deepcopy(optimizer.state_dict()))  # new moment tensors
        gradients = [th.randn(tensor.shape, generator=generator) for tensor in stacked]
        for tensor, gradient in zip(stacked, gradients):
            tensor.grad = gradient.clone()
        for run, part in zip(lone, rows):
            for tensor, gradient in zip(run, gradients):
                tensor.grad = gradient[part].clone()
        optimizer.step()
        for lone_optimizer in lone_optimizers:
            lone_optimizer.step()
        for run, part, lone_optimizer in zip(lone, rows, lone_optimizers):
            for stacked_tensor, lone_tensor in zip(stacked, run):
                assert th.equal(stacked_tensor.detach()[part], lone_tensor.detach()), (step, stacked_tensor.shape)
                for moment in ("exp_avg", "exp_avg_sq"):
                    assert th.equal(optimizer.state[stacked_tensor][moment][part],
                                    lone_optimizer.state[lone_tensor][moment]), (step, moment)


def test_the_stacks_adam_steps_each_runs_rows_as_that_runs_own_adam_after_its_state_is_reloaded():
    """Its views of the runs' rows are kept between steps: after ``load_state_dict`` (new moment tensors) and
    with two parameter groups, each run's rows must still move as a lone Adam moves that run's tensors."""
    generator = th.Generator().manual_seed(0)
    shapes, rows = [(6, 5, 7), (6, 1, 7), (6, 1, 1)], [slice(0, 2), slice(2, 6)]
    stacked = [th.randn(shape, generator=generator).requires_grad_() for shape in shapes]
    lone = [[tensor[part].detach().clone().requires_grad_() for tensor in stacked] for part in rows]
    settings = {"lr": 1e-2, "eps": 1e-5, "fused": True}
    optimizer = RunSlicedAdam([{"params": stacked[:2]}, {"params": stacked[2:], "lr": 3e-2}], rows, **settings)
    lone_optimizers = [th.optim.Adam([{"params": run[:2]}, {"params": run[2:], "lr": 3e-2}], **settings)
                       for run in lone]
    assert_adam_steps_each_run_as_its_own(optimizer, lone_optimizers, stacked, lone, rows, generator, 4, reload_at=2)


def test_the_stacks_adam_steps_a_whole_tensor_only_where_that_is_each_runs_own_step(monkeypatch):
    """An Adam kernel that rounds a tensor of more than 20 elements otherwise than a smaller one: the probe
    finds the shapes where a whole stacked tensor would not step a run's rows as that run's own tensor, the
    stack slices those and steps the others whole, and every run's rows still move as its lone Adam moves
    them (the lone optimizers take the same kernel)."""
    import torch.optim.adam as torch_adam

    from sb3_murppo.common.learning import stacked_seeds

    real_adam = torch_adam.adam

    def rounding_by_size(params, *args, **kwargs):
        real_adam(params, *args, **kwargs)
        with th.no_grad():
            for tensor in params:
                if tensor.numel() > 20:
                    tensor.mul_(1.001)

    monkeypatch.setattr(stacked_seeds, "_WHOLE_STEP_IS_EXACT", {})
    monkeypatch.setattr(torch_adam, "adam", rounding_by_size)
    generator = th.Generator().manual_seed(1)
    # whole numbers of 16-element lane blocks per run, where torch's own fused kernel steps the whole as the rows
    shapes, rows = [(6, 4, 8), (6, 1, 8), (6, 1, 1)], [slice(0, 2), slice(2, 6)]
    settings = {"lr": 1e-2, "eps": 1e-5, "fused": True}
    group = {**th.optim.Adam([th.zeros(1, requires_grad=True)], **settings).param_groups[0]}
    # (6, 4, 8): 64 and 128 elements per run, over 20 as the whole is; (6, 1, 8): 16 and 32; (6, 1, 1): all under
    assert [stacked_seeds.whole_step_is_exact(th.zeros(shape), rows, group) for shape in shapes] == [True, False,
                                                                                                     True]
    stacked = [th.randn(shape, generator=generator).requires_grad_() for shape in shapes]
    lone = [[tensor[part].detach().clone().requires_grad_() for tensor in stacked] for part in rows]
    optimizer = RunSlicedAdam([{"params": stacked}], rows, **settings)
    lone_optimizers = [th.optim.Adam(run, **settings) for run in lone]
    assert_adam_steps_each_run_as_its_own(optimizer, lone_optimizers, stacked, lone, rows, generator, 3)
    _, _, whole, sliced = optimizer._sliced[0]
    assert [tuple(p.shape) for p in whole] == [(6, 4, 8), (6, 1, 1)] and [tuple(p.shape) for p in sliced] == [
        (6, 1, 8)]


def test_the_relative_frames_and_scan_memory_stack_too():
    kwargs = {"policy_kwargs": {"relative_scan": True, "relative_move": True}, "epsilon_breaks_hold": False}
    models = train_stacked_seeds(MURPPO, [4, 5], 240, n_envs=2, env_kwargs={**TINY_ENV, "scan_memory": 0.9},
                                 **TINY, **kwargs)
    for seed, stacked in zip([4, 5], models):
        assert_same_run(lone_run(MURPPO, seed, 240, {"scan_memory": 0.9}, **kwargs), stacked)


@pytest.mark.parametrize("rows, out_features", [(1, 9), (2, 9), (3, 9), (2, 64), (16, 9)])
def test_a_stacked_layer_computes_each_run_as_its_lone_layer(rows, out_features):
    """Shapes where a BLAS library picks its batched kernel by the batch count (MKL on AVX2: 9 outputs, a
    few rows): each run's rows of the stacked product are its lone layer's, forward and backward."""
    from sb3_murppo.common.networks.per_uav import BatchedLinear

    th.manual_seed(0)
    team, runs = 3, 5
    stacked = BatchedLinear(team * runs, 64, out_features)
    stacked.run_sizes = (team,) * runs
    x = th.randn(rows, team * runs, 64).transpose(0, 1)  # agent-major view of slot-major rows, as in a rollout
    output = stacked(x)
    output.pow(2).sum().backward()
    for run, block in enumerate(slice(run * team, (run + 1) * team) for run in range(runs)):
        lone = BatchedLinear(team, 64, out_features)
        with th.no_grad():
            lone.weight.copy_(stacked.weight[block])
            lone.bias.copy_(stacked.bias[block])
        lone_x = x.transpose(0, 1)[:, block].contiguous().transpose(0, 1)
        lone_output = lone(lone_x)
        lone_output.pow(2).sum().backward()
        assert th.equal(output[block], lone_output), run
        assert th.equal(stacked.weight.grad[block], lone.weight.grad), run
        assert th.equal(stacked.bias.grad[block], lone.bias.grad), run


def test_a_stacked_layer_takes_its_product_run_by_run_where_one_product_rounds_otherwise(monkeypatch):
    """A BLAS whose kernel for a batch of more than one run's rows rounds otherwise (here: by a factor): the
    shape's probe finds it, and the layer takes each run's product on its own; an exact one keeps one product."""
    from sb3_murppo.common.networks import per_uav

    one_product = th.baddbmm

    def rounding_by_batch_count(bias, x, weight):
        output = one_product(bias, x, weight)
        return output * 1.001 if weight.shape[0] > 3 else output

    monkeypatch.setattr(per_uav, "_ONE_PRODUCT_IS_EXACT", {})
    th.manual_seed(2)
    stacked = per_uav.BatchedLinear(12, 16, 8)
    stacked.run_sizes = (3,) * 4
    x = th.randn(12, 5, 16)
    assert per_uav.one_product_is_exact(stacked.bias, x, stacked.weight, (3,) * 4)  # torch's own product
    monkeypatch.setattr(per_uav, "_ONE_PRODUCT_IS_EXACT", {})
    monkeypatch.setattr(per_uav.th, "baddbmm", rounding_by_batch_count)
    output = stacked(x)
    assert not per_uav.one_product_is_exact(stacked.bias, x, stacked.weight, (3,) * 4)
    for block in (slice(run * 3, (run + 1) * 3) for run in range(4)):
        lone = per_uav.BatchedLinear(3, 16, 8)
        with th.no_grad():
            lone.weight.copy_(stacked.weight[block])
            lone.bias.copy_(stacked.bias[block])
        assert th.equal(output[block], lone(x[block]))
    stacked.run_sizes = None
    assert not th.equal(stacked(x)[:3], output[:3])  # one product for all rows: this BLAS's other rounding


def test_a_stacked_seeds_logged_figures_per_uav_are_its_lone_runs():
    """The per-UAV means over an update's minibatches (``train/approx_kl/uav_i``, ...), run by run."""
    from sb3_murppo.common.learning.stacked_seeds import StackedSeedsMixin

    class Stack:
        env = type("Env", (), {"run_rows": [slice(run * 3, (run + 1) * 3) for run in range(5)]})()

    th.manual_seed(1)
    logs = {"approx_kl": [th.rand(15) * 1e-2 for _ in range(40)]}
    stacked = StackedSeedsMixin._per_uav_means(Stack(), logs)["approx_kl"]
    for block in Stack.env.run_rows:
        lone = MURPPO._per_uav_means(None, {"approx_kl": [value[block].clone() for value in logs["approx_kl"]]})
        np.testing.assert_array_equal(stacked[block], lone["approx_kl"])


def test_an_update_of_one_seed_leaves_the_other_seeds_bit_identical():
    """Seed 1 trains to the same bits beside seed 0 or beside seed 7: nothing of one run enters another's."""
    beside_0 = train_stacked_seeds(MURPPO, [0, 1], 240, n_envs=2, env_kwargs=TINY_ENV, **TINY)[1]
    beside_7 = train_stacked_seeds(MURPPO, [7, 1], 240, n_envs=2, env_kwargs=TINY_ENV, **TINY)[1]
    assert_same_run(beside_0, beside_7)
    other = train_stacked_seeds(MURPPO, [7, 1], 240, n_envs=2, env_kwargs=TINY_ENV, **TINY)[0]
    assert not th.equal(other.policy.move_branch.weight, beside_7.policy.move_branch.weight)


def test_the_stacked_env_steps_each_runs_copies_as_its_lone_env():
    seeds, copies, m = [3, 7], 2, 3
    stacked = envs.StackedSeedsVecEnv(seeds, n_envs=copies, **TINY_ENV)
    lone = [envs.make_vec_env(n_envs=copies, seed=seed, **TINY_ENV) for seed in seeds]
    assert (stacked.n_uavs, stacked.team_size, stacked.n_copies, stacked.num_envs) == (6, 3, 2, 12)

    def of_run(x: np.ndarray, run: int) -> np.ndarray:  # slot c·(S·m) + s·m + a → the lone run's c·m + a
        return x.reshape(copies, len(seeds), m, *x.shape[1:])[:, run].reshape(copies * m, *x.shape[1:])

    observations, lone_observations = stacked.reset(), [env.reset() for env in lone]
    rng = np.random.default_rng(0)
    for _ in range(45):  # past two automatic resets (T = 20)
        for run in range(len(seeds)):
            np.testing.assert_array_equal(of_run(observations, run), lone_observations[run])
        actions = [rng.integers(0, 9, size=(copies * m, 2)) for _ in seeds]
        joined = np.stack([a.reshape(copies, m, 2) for a in actions], axis=1).reshape(-1, 2)
        observations, rewards, dones, infos = stacked.step(joined)
        steps = [env.step(a) for env, a in zip(lone, actions)]
        lone_observations = [step[0] for step in steps]
        for run, (_, lone_rewards, lone_dones, lone_infos) in enumerate(steps):
            np.testing.assert_array_equal(of_run(rewards, run), lone_rewards)
            np.testing.assert_array_equal(of_run(dones, run), lone_dones)
            slots = np.flatnonzero(stacked.run_index == run)
            assert [infos[i]["localized"] for i in slots] == [info["localized"] for info in lone_infos]


def test_split_models_are_ordinary_model_files(tmp_path):
    models = train_stacked_seeds(MURPPO, [0, 1], 120, n_envs=2, env_kwargs=TINY_ENV, **TINY)
    venv = envs.make_vec_env(n_envs=2, seed=3, **TINY_ENV)
    observations = venv.reset()
    for seed, model in zip([0, 1], models):
        model.save(tmp_path / f"seed{seed}.zip")
        loaded = MURPPO.load(tmp_path / f"seed{seed}.zip", env=venv)
        assert loaded.n_uavs == 3 and loaded.num_timesteps == 120
        np.testing.assert_array_equal(loaded.predict(observations, deterministic=True)[0],
                                      model.predict(observations, deterministic=True)[0])


@pytest.mark.parametrize("make, field", [
    (lambda: StackedSeeds(MAPPO, [0, 1], env_kwargs=TINY_ENV), "algorithm MAPPO cannot stack seeds"),
    (lambda: StackedSeeds(MAA2C, [0, 1], env_kwargs=TINY_ENV), "algorithm MAA2C cannot stack seeds"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs=TINY_ENV, policy="MlpGruPolicy"), "policy='MlpGruPolicy'"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs=TINY_ENV, warm_start={"episodes": 2}), "warm_start"),
    (lambda: StackedSeeds(MURPPO, [0, 0], env_kwargs=TINY_ENV), "seeds=[0, 0] is invalid"),
    (lambda: StackedSeeds(MURPPO, [], env_kwargs=TINY_ENV), "seeds=[] is invalid"),
    (lambda: StackedSeeds(MURPPO, [0, 2**32], env_kwargs=TINY_ENV), "seeds=[0, 4294967296] is invalid: distinct "
     "integers in [0, 2**32)"),
    (lambda: StackedSeeds(MURPPO, [0, 1], n_envs=-1, env_kwargs=TINY_ENV), "n_envs=-1 is invalid"),
    (lambda: StackedSeeds(MURPPO, [0, 1], n_envs=1.5, env_kwargs=TINY_ENV), "n_envs=1.5 is invalid"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs=TINY_ENV, seed=3), "seed is set by the stack"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs=TINY_ENV, policy_kwargs={"optimizer_class": th.optim.SGD}),
     "optimizer_class=SGD cannot stack seeds"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs=TINY_ENV).learn(0), "total_timesteps=0 is invalid"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs=TINY_ENV, keep_freed_memory="yes"),
     "keep_freed_memory='yes' is invalid: True or False"),
    (lambda: StackedSeeds(MURPPO, [0, 1], env_kwargs="easy"), "env_kwargs='easy' is invalid: a dict"),
])
def test_what_cannot_stack_is_refused_in_one_line(make, field):
    with pytest.raises(ValueError) as error:
        make()
    assert field in str(error.value) and "\n" not in str(error.value)


def test_compare_stacks_a_runs_seeds_on_at_most_one_task_per_worker():
    from sb3_murppo.scripts.compare import seed_stacks

    assert seed_stacks([0, 1, 2], workers=2) == [[0, 1], [2]]
    assert seed_stacks([0, 1, 2, 3, 4], workers=1) == [[0, 1, 2, 3, 4]]
    assert seed_stacks([3, 4], workers=8) == [[3], [4]]


@pytest.mark.slow
def test_compare_stack_seeds_writes_the_seed_by_seed_results(tmp_path):
    """The same records and models with and without --stack-seeds (3 seeds on 2 workers: stacks of seeds 0-1
    and of seed 2); MAPPO trains seed by seed in both."""
    def compare(out, *extra):
        result = subprocess.run([sys.executable, "-m", "sb3_murppo", "compare", "--seeds", "3", "--episodes", "2",
                                 "--eval-episodes", "2", "--workers", "2", "--scenario", "easy", "--algos", "murppo",
                                 "ippo", "mappo", "--no-plots", "--out", str(out), *extra],
                                capture_output=True, text=True, timeout=600, cwd=ROOT)
        assert result.returncode == 0, result.stderr[-3000:]
        return result

    stacking = compare(tmp_path / "stacked", "--stack-seeds")
    assert ("--stack-seeds: stacking the seeds of ippo, murppo; mappo trains seed by seed (only feedforward MURPPO "
            "and IPPO without a warm start stack)") in stacking.stdout
    compare(tmp_path / "lone")
    for run in ("murppo", "ippo", "mappo"):
        for seed in (0, 1, 2):
            stacked, lone = (json.loads((tmp_path / kind / "runs" / f"{run}_seed{seed}.json").read_text())
                             for kind in ("stacked", "lone"))
            assert stacked["key"] == lone["key"]
            for field in ("history", "kl", "episodes", "exploration"):
                assert stacked["result"][field] == lone["result"][field], (run, seed, field)
            models = [MURPPO if run == "murppo" else IPPO if run == "ippo" else MAPPO][0]
            a, b = (models.load(tmp_path / kind / "models" / f"{run}_seed{seed}.zip") for kind in ("stacked", "lone"))
            for name, tensor in a.policy.state_dict().items():
                assert th.equal(tensor, b.policy.state_dict()[name]), (run, seed, name)
    assert (tmp_path / "stacked" / "final_eval.csv").read_text() == (tmp_path / "lone" / "final_eval.csv").read_text()
    # the records are interchangeable: the seed-by-seed folder needs no training with --stack-seeds
    again = compare(tmp_path / "lone", "--stack-seeds")
    assert "Reusing 9 finished runs" in again.stdout


@pytest.mark.parametrize("keep", [True, False, np.False_], ids=["True", "False", "numpy-False"])
def test_a_stack_raises_the_heap_thresholds_when_it_trains_unless_told_not_to(monkeypatch, keep):
    from sb3_murppo.common.learning import heap

    calls = []
    monkeypatch.setattr(heap, "keep_freed_memory", lambda: calls.append("raised") or True)
    stack = StackedSeeds(IPPO, [0, 1], n_envs=2, env_kwargs=TINY_ENV, keep_freed_memory=keep, **TINY)
    assert calls == []  # building the stack changes nothing in the process
    stack.learn(40)
    assert calls == (["raised"] if keep else [])
