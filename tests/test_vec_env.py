"""The SB3 vector views: the batched world (default) and the SuperSuit reference adapter, their shared slot
layout, seeding, truncation and infos, and their equality on every preset."""

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv

import envs

TINY = {"scenario": "easy", "max_steps": 10}
BACKENDS = pytest.mark.parametrize("backend", envs.BACKENDS)


def run(venv, steps, seed=0):
    rng = np.random.default_rng(seed)
    trace = [venv.reset()]
    for _ in range(steps):
        obs, rewards, dones, infos = venv.step(rng.integers(0, 9, size=(venv.num_envs, 2)))
        trace.append(obs)
    return np.stack(trace)


@BACKENDS
def test_slots_and_agent_index(backend):
    venv = envs.make_vec_env(n_envs=3, seed=0, backend=backend, **TINY)
    assert isinstance(venv, VecEnv)
    assert venv.num_envs == 9
    np.testing.assert_array_equal(venv.agent_index, [0, 1, 2] * 3)
    np.testing.assert_array_equal(venv.copy_index, [0, 0, 0, 1, 1, 1, 2, 2, 2])
    obs = venv.reset()
    assert obs.shape == (9, 9) and obs.dtype == np.float32
    # slot = copy * m + agent: the x coordinate of slot 4 is copy 1's uav_1
    first = venv.unwrapped.get_attr("uav_positions", indices=[4])[0]
    assert obs[4, 0] == pytest.approx(first[1, 0] / 1000)
    venv.close()


@BACKENDS
def test_env_kwargs_as_a_dict_as_sb3_takes_them(backend):
    """``make_vec_env(env_kwargs={...})``, SB3's form, is the same env as the fields given as keyword arguments;
    a field given both ways, or env_kwargs that is not a dict, is refused by name before any env is built."""
    as_dict = envs.make_vec_env(n_envs=2, seed=3, backend=backend, env_kwargs={**TINY, "n_uavs": 4})
    as_keywords = envs.make_vec_env(n_envs=2, seed=3, backend=backend, n_uavs=4, **TINY)
    split = envs.make_vec_env(n_envs=2, seed=3, backend=backend, env_kwargs={"n_uavs": 4}, **TINY)
    traces = [run(venv, 12) for venv in (as_dict, as_keywords, split)]
    assert as_dict.num_envs == 8
    np.testing.assert_array_equal(traces[0], traces[1])
    np.testing.assert_array_equal(traces[0], traces[2])
    with pytest.raises(ValueError, match=r"\['n_uavs'\] given both in env_kwargs and as keyword arguments"):
        envs.make_vec_env(n_envs=2, backend=backend, env_kwargs={"n_uavs": 4}, n_uavs=5)
    with pytest.raises(ValueError, match="^env_kwargs='easy' is invalid: a dict"):
        envs.make_vec_env(n_envs=2, backend=backend, env_kwargs="easy")


@BACKENDS
def test_sb3_seed_call_works(backend):
    venv = envs.make_vec_env(n_envs=1, backend=backend, **TINY)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0)  # calls env.seed()
    model.learn(48)


@BACKENDS
def test_copies_distinct_and_reproducible(backend):
    venv = envs.make_vec_env(n_envs=4, seed=7, backend=backend, **TINY)
    first = run(venv, 25)
    copies = first[0].reshape(4, 3, 9)
    assert len({copies[c].tobytes() for c in range(4)}) == 4
    again = envs.make_vec_env(n_envs=4, seed=7, backend=backend, **TINY)
    np.testing.assert_array_equal(first, run(again, 25))
    other = envs.make_vec_env(n_envs=4, seed=8, backend=backend, **TINY)
    assert not np.array_equal(first, run(other, 25))


@BACKENDS
def test_unseeded_copies_differ(backend):
    venv = envs.make_vec_env(n_envs=3, backend=backend, **TINY)
    copies = venv.reset().reshape(3, 3, 9)
    assert len({copies[c].tobytes() for c in range(3)}) == 3


def test_multiprocess_seeds_distinct_and_match_in_process():
    venv = envs.make_vec_env(n_envs=4, seed=3, num_cpus=2, backend="supersuit", **TINY)
    try:
        multi = run(venv, 12)
    finally:
        venv.close()
    copies = multi[0].reshape(4, 3, 9)
    assert len({copies[c].tobytes() for c in range(4)}) == 4
    local = run(envs.make_vec_env(n_envs=4, seed=3, **TINY), 12)
    np.testing.assert_array_equal(multi, local)


@BACKENDS
def test_truncation_dones_and_infos(backend):
    venv = envs.make_vec_env(n_envs=2, seed=0, backend=backend, **TINY)
    venv.reset()
    for t in range(10):
        obs, rewards, dones, infos = venv.step(np.zeros((6, 2), dtype=np.int64))
        assert dones.dtype == np.bool_
        assert len({id(info) for info in infos}) == 6
        if t < 9:
            assert not dones.any()
    assert dones.all()
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (9,)
        assert info["terminal_observation"][4] == pytest.approx(1.0)  # t/T = 1 at the end
        assert "episode" in info and info["episode"]["l"] == 10
        assert "episode_localization_rate" in info
        assert "reset_info" not in info
    assert obs[0, 4] == 0.0  # auto-reset: the next episode's first observation


def test_multiprocess_infos_are_distinct_objects():
    venv = envs.make_vec_env(n_envs=2, seed=0, num_cpus=2, backend="supersuit", **TINY)
    try:
        venv.reset()
        _, _, _, infos = venv.step(np.zeros((6, 2), dtype=np.int64))
        assert len({id(info) for info in infos}) == 6
    finally:
        venv.close()


@BACKENDS
def test_render_mode_attribute_and_frame(backend):
    venv = envs.make_vec_env(n_envs=2, seed=0, render_mode="rgb_array", backend=backend, **TINY)
    assert venv.get_attr("render_mode") == ["rgb_array"] * 6
    venv.reset()
    frame = venv.render()
    assert frame.ndim == 3


def test_env_method_render_draws_each_slots_copy_as_the_supersuit_backend_does():
    """``env_method("render")``: every slot's copy drawn, the same frames on both backends after the same
    steps; without a render mode, None for every slot (and gymnasium's warning)."""
    frames = {}
    for backend in ("supersuit", "batched"):
        venv = envs.make_vec_env(n_envs=2, seed=3, render_mode="rgb_array", backend=backend, **TINY)
        venv.reset()
        frames[backend] = []
        for step in range(13):  # past the end of the first episodes (T = 10): the trajectories start again
            venv.step(np.ones((6, 2), dtype=np.int64))
            if step in (2, 12):
                frames[backend] += venv.env_method("render", indices=[0, 4])
        venv.close()
    assert len(frames["batched"]) == 4
    for supersuit_frame, batched_frame in zip(frames["supersuit"], frames["batched"]):
        assert supersuit_frame.ndim == 3 and np.array_equal(supersuit_frame, batched_frame)
    assert not np.array_equal(frames["batched"][0], frames["batched"][1])  # slots 0 and 4: copies 0 and 1
    for backend in ("supersuit", "batched"):
        venv = envs.make_vec_env(n_envs=1, seed=0, backend=backend, **TINY)
        venv.reset()
        with pytest.warns(UserWarning, match="render_mode"):
            assert venv.env_method("render") == [None, None, None]
        venv.close()


@BACKENDS
def test_bad_vec_actions(backend):
    venv = envs.make_vec_env(n_envs=1, seed=0, backend=backend, **TINY)
    venv.reset()
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((2, 2), dtype=np.int64))
    with pytest.raises(TypeError, match="integers"):
        venv.step(np.zeros((3, 2), dtype=np.float32))
    for slot, action in ((0, (9, 0)), (2, (0, 9)), (1, (-1, 0)), (2, (0, -1))):  # each column, each bound
        actions = np.zeros((3, 2), dtype=np.int64)
        actions[slot] = action
        message = rf"= \({action[0]}, {action[1]}\) is out of range"
        with pytest.raises(ValueError, match=message):
            venv.step(actions)


def test_bad_backend_and_batched_workers():
    with pytest.raises(ValueError, match=r"backend='gpu' is invalid: allowed are \['batched', 'supersuit'\]"):
        envs.make_vec_env(n_envs=1, backend="gpu")
    with pytest.raises(ValueError, match="num_cpus=2 is invalid with backend='batched'"):
        envs.make_vec_env(n_envs=2, num_cpus=2)


def _same(a, b) -> bool:
    """Equal values of equal types, arrays element for element (infos hold tuples, None, floats, arrays)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and set(a) == set(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("scenario", envs.SCENARIOS)
def test_backends_are_equal(scenario):
    """Same seed, same actions: the batched world and the SuperSuit reference give identical observations,
    rewards, dones, infos and reset infos, through two automatic resets, on every preset (``hard`` too: every
    copy draws its noise from its own generator, as a lone env does)."""
    kwargs = {"scenario": scenario, "max_steps": 12, "n_uavs": 4, "monitor": False}
    reference = envs.make_vec_env(n_envs=3, seed=11, backend="supersuit", **kwargs)
    batched = envs.make_vec_env(n_envs=3, seed=11, backend="batched", **kwargs)
    np.testing.assert_array_equal(reference.reset(), batched.reset())
    assert all(_same(a, b.copy()) for a, b in zip(reference.reset_infos, batched.reset_infos))
    rng = np.random.default_rng(0)
    detections = 0
    for _ in range(30):
        actions = rng.integers(0, 9, size=(reference.num_envs, 2))
        expected, got = reference.step(actions), batched.step(actions)
        for k in range(3):  # observations, rewards, dones
            assert expected[k].dtype == got[k].dtype
            np.testing.assert_array_equal(expected[k], got[k])
        assert all(_same(dict(a), b.copy()) for a, b in zip(expected[3], got[3]))
        assert all(_same(a, b.copy()) for a, b in zip(reference.reset_infos, batched.reset_infos))
        detections += sum(info["detected"] for info in expected[3])
    assert detections > 0  # the episodes exercised the sensing, not only the moves


def test_slot_info_reads_like_a_dict():
    """A batched slot info fills itself on first use: reads, writes, copies and pickles see the env's keys."""
    import pickle

    from envs.infos import INFO_KEYS

    venv = envs.make_vec_env(n_envs=1, seed=0, backend="batched", monitor=False, **TINY)
    venv.reset()
    _, _, _, infos = venv.step(np.zeros((3, 2), dtype=np.int64))
    info = infos[1]
    assert info.get("episode") is None  # a key the env never sets: answered without filling
    info["extra"] = 1
    assert set(info) >= {"position", "detected", "extra"} and info["extra"] == 1
    assert pickle.loads(pickle.dumps(info)) == info.copy() == dict(info) == {**info}
    assert type(info.copy()) is dict and info["scan"] == 0
    # a copy of a dict not read yet: the env's keys in their order, then the keys set on it
    unread = infos[2]
    unread["terminal_observation"] = "last"
    copied = unread.copy()
    assert list(copied) == [*INFO_KEYS, "terminal_observation"] and dict(unread) == copied
    # the team's entries are the same for a copy's UAVs, but every dict owns its lists
    infos[0]["source_positions"].append((0.0, 0.0))
    assert len(infos[1]["source_positions"]) == 1 and infos[0]["source_position"] == infos[1]["source_position"]


def test_bad_env_kwarg_in_vec_env():
    with pytest.raises(ValueError, match="not_a_field"):
        envs.make_vec_env(n_envs=1, not_a_field=3)


def test_slot_vec_monitor_is_sb3s_vec_monitor(tmp_path):
    """SlotVecMonitor visits only the ended slots; SB3's VecMonitor around the same env gives the same
    observations, rewards, dones, infos (``episode`` records but the wall-clock ``t``), counters and file rows."""
    import csv

    from stable_baselines3.common.vec_env import VecMonitor

    from envs.infos import UNREAD

    kwargs = {"n_envs": 2, "seed": 5, "monitor": False, "scenario": "easy", "max_steps": 7}
    ours = envs.SlotVecMonitor(envs.make_vec_env(**kwargs), filename=str(tmp_path / "ours"))
    sb3 = VecMonitor(envs.make_vec_env(**kwargs), filename=str(tmp_path / "sb3"))
    np.testing.assert_array_equal(ours.reset(), sb3.reset())
    rng = np.random.default_rng(1)
    ended = 0
    for _ in range(20):
        actions = rng.integers(0, 9, size=(ours.num_envs, 2))
        (obs, rewards, dones, infos), expected = ours.step(actions), sb3.step(actions)
        for k in range(3):
            np.testing.assert_array_equal(expected[k], (obs, rewards, dones)[k])
        for a, b in zip(expected[3], infos):
            if "episode" in a:  # the ended slot's copy is not read yet: only the keys set on it are there
                assert sorted(key for key in dict.keys(b) if key is not UNREAD) == [
                    "TimeLimit.truncated", "episode", "terminal_observation"]
            a, b = dict(a), dict(b)
            if "episode" in a:
                ended += 1
                assert {k: v for k, v in a.pop("episode").items() if k != "t"} == \
                    {k: v for k, v in b.pop("episode").items() if k != "t"}
            assert "episode" not in b and _same(a, b)
    assert ended == 2 * ours.num_envs and ours.episode_count == sb3.episode_count == ended
    ours.close(), sb3.close()
    rows = [[row[:2] for row in csv.reader(open(tmp_path / f"{name}.monitor.csv"))][1:] for name in ("ours", "sb3")]
    assert rows[0] == rows[1] and len(rows[0]) == ended + 1  # the header row, then one row per episode


def test_episode_buffer_is_sb3s():
    """The algorithms read SB3's episode buffer from the ended slots only: the same records as SB3's own loop
    over every slot."""
    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_murppo import MURPPO

    model = MURPPO("MlpPolicy", envs.make_vec_env(n_envs=2, seed=0, **TINY), n_steps=10, batch_size=10, seed=0)
    from collections import deque

    venv = model.get_env()
    venv.reset()
    model.ep_info_buffer, model.ep_success_buffer = deque(maxlen=100), deque(maxlen=100)  # as SB3's learn sets them
    reference = deque(maxlen=100)
    for _ in range(25):
        _, _, dones, infos = venv.step(np.zeros((venv.num_envs, 2), dtype=np.int64))
        model._update_info_buffer(infos, dones)
        saved, model.ep_info_buffer = model.ep_info_buffer, reference
        BaseAlgorithm._update_info_buffer(model, infos, dones)
        reference, model.ep_info_buffer = model.ep_info_buffer, saved
    assert len(reference) == 2 * venv.num_envs and list(model.ep_info_buffer) == list(reference)


def test_slot_infos_are_a_snapshot_of_their_step():
    """A slot info first read after later steps and resets still tells of its own step: the world's arrays it
    reads are copied at the step, not read where the world keeps changing them."""
    from envs.infos import StepInfos

    venv = envs.make_vec_env(n_envs=2, seed=3, backend="batched", monitor=False, **TINY)
    venv.reset()
    rng = np.random.default_rng(2)
    unread, read_at_once = [], []
    for _ in range(2 * TINY["max_steps"] - 1):
        _, _, dones, infos = venv.step(rng.integers(0, 9, size=(venv.num_envs, 2)))
        if not dones.any():  # (a step that ends episodes resets them before it returns)
            unread.append(infos)
            read_at_once.append([dict(info) for info in StepInfos(venv.world).slot_infos()])
    assert len(unread) == 2 * TINY["max_steps"] - 2  # all but the step that ended the episodes
    for infos, expected in zip(unread, read_at_once):
        assert all(_same(dict(info), reference) for info, reference in zip(infos, expected))
    assert unread[0][0]["position"] != read_at_once[-1][0]["position"]  # the UAV had moved meanwhile


def _fresh_slot_infos(venv):
    from envs.infos import StepInfos

    return StepInfos(venv.world).slot_infos()


def test_slot_info_list_fills_on_first_use_and_is_the_list_of_its_dicts():
    """A batched step's list of infos holds nothing until it is used and knows its length; any use fills it
    with the step's dicts, and it answers as the plain list of them: reads, loops, comparisons, writes,
    concatenation, copies and pickles."""
    import copy
    import json
    import pickle

    from envs.infos import SlotInfo, SlotInfos

    venv = envs.make_vec_env(n_envs=2, seed=0, backend="batched", monitor=False, **TINY)
    venv.reset()
    venv.step(np.ones((venv.num_envs, 2), dtype=np.int64))
    plain = [dict(info) for info in _fresh_slot_infos(venv)]
    infos = _fresh_slot_infos(venv)
    assert isinstance(infos, SlotInfos) and isinstance(infos, list)
    assert len(infos) == venv.num_envs and list.__len__(infos) == 0  # len() alone does not fill it
    assert bool(infos)
    assert infos[-1] == plain[-1] and list.__len__(infos) == venv.num_envs  # the first use filled it
    assert isinstance(infos[0], SlotInfo) and infos[0] is infos[0]

    uses = {
        "iterate": lambda x: [dict(i) for i in x],
        "reversed": lambda x: [dict(i) for i in reversed(x)],
        "slice": lambda x: [dict(i) for i in x[1:4]],
        "equal": lambda x: (x == plain, plain == x, x != plain, plain != x),
        "contains": lambda x: plain[2] in x,
        "index": lambda x: x.index(plain[3]),
        "count": lambda x: x.count(plain[0]),
        "add": lambda x: [dict(i) for i in x + [{}]],
        "radd": lambda x: [dict(i) for i in [{}] + x],
        "repeat": lambda x: (len(x * 2), len(2 * x)),
        "list": lambda x: [dict(i) for i in list(x)],
        "json": lambda x: json.loads(json.dumps(x)),  # json's C encoder, which writes {} for an empty dict
        "extend": lambda x: len([*x]),
        "pickle": lambda x: [dict(i) for i in pickle.loads(pickle.dumps(x))],
        "deepcopy": lambda x: [dict(i) for i in copy.deepcopy(x)],
        "copy": lambda x: [dict(i) for i in copy.copy(x)],
        "method copy": lambda x: [dict(i) for i in x.copy()],
        "repr": lambda x: repr(x) == repr(plain),
        "write": lambda x: (x.__setitem__(1, {"mine": 1}), x[1], len(x))[1:],
        "append": lambda x: (x.append({"mine": 2}), len(x), x[-1])[1:],
        "insert": lambda x: (x.insert(0, {"mine": 3}), len(x), x[0], dict(x[1]))[1:],
        "pop": lambda x: (dict(x.pop()), len(x)),
        "delete": lambda x: (x.__delitem__(0), len(x), dict(x[0]))[1:],
        "clear": lambda x: (x.clear(), len(x))[1],
        "in place add": lambda x: len(x.__iadd__([{}])),
        "in place repeat": lambda x: len(x.__imul__(2)),
    }
    for name, use in uses.items():
        ours, reference = _fresh_slot_infos(venv), [dict(info) for info in _fresh_slot_infos(venv)]
        assert use(ours) == use(reference), name
    assert type(pickle.loads(pickle.dumps(_fresh_slot_infos(venv)))) is list
    assert SlotInfos([{"a": 1}]) == [{"a": 1}] and len(SlotInfos([{"a": 1}, {}])) == 2  # a list of given items


def test_steps_where_no_episode_ended_hand_back_unfilled_infos():
    """Through the monitor, a step of the batched backend where no episode ended returns its list of infos
    unfilled (a training loop reads infos only where episodes end); the SuperSuit backend's are a new plain
    list each step, as SB3's VecMonitor makes them; both read the same dicts."""
    from envs.infos import SlotInfos

    batched = envs.make_vec_env(n_envs=2, seed=4, backend="batched", **TINY)
    supersuit = envs.make_vec_env(n_envs=2, seed=4, backend="supersuit", **TINY)
    batched.reset(), supersuit.reset()
    rng = np.random.default_rng(5)
    kept = []
    for _ in range(TINY["max_steps"] + 2):
        actions = rng.integers(0, 9, size=(batched.num_envs, 2))
        _, _, dones, infos = batched.step(actions)
        _, _, _, reference = supersuit.step(actions)
        assert type(reference) is list and (reference is not kept[-1][1] if kept else True)
        if not dones.any():
            assert isinstance(infos, SlotInfos) and list.__len__(infos) == 0
        else:
            assert all("episode" in info and "terminal_observation" in info for info in infos)
        kept.append((infos, reference))
    for infos, reference in kept:
        assert len(infos) == len(reference)
        for ours, theirs in zip(infos, reference):
            assert _same({k: v for k, v in ours.items() if k not in ("terminal_observation", "episode")},
                         {k: v for k, v in theirs.items() if k not in ("terminal_observation", "episode")})


def test_reset_infos_of_copies_out_of_step():
    """Copies reset together end together, and the reset infos are replaced whole; a copy whose clock is out of
    step with the others (put there by hand: the batched world keeps them in step) replaces only its own."""
    from envs.infos import StepInfos

    venv = envs.make_vec_env(n_envs=3, seed=2, backend="batched", monitor=False, **TINY)
    venv.reset()
    venv.world.t[1] += 4  # copy 1 ends its episode 4 steps before the others
    zeros = np.zeros((venv.num_envs, 2), dtype=np.int64)
    before = [dict(info) for info in venv.reset_infos]
    for _ in range(TINY["max_steps"] - 4):
        _, _, dones, _ = venv.step(zeros)
    assert dones.tolist() == [False] * 3 + [True] * 3 + [False] * 3
    after = [dict(info) for info in venv.reset_infos]
    assert len(after) == venv.num_envs
    assert after[:3] == before[:3] and after[6:] == before[6:] and after[3:6] != before[3:6]
    assert after[3:6] == [dict(info) for info in StepInfos(venv.world).slot_infos()][3:6]  # copy 1's new start
