"""The compiled trainer and its host loop on the trivial env.

One trainer (one compiled chunk) serves every test here: it learns, vmaps over seeds, resumes
bitwise, falls back over a corrupted checkpoint and never re-traces.
"""
import json
import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from seanav_jax.config import NetworkConfig, PPOConfig, TrainConfig, replace
from seanav_jax.envs.trivial import PointGoalEnv
from seanav_jax.envs.types import Observation
from seanav_jax.io.checkpoint import (latest_checkpoint, list_checkpoints, load_checkpoint, save_checkpoint,
                                      verify_checkpoint)
from seanav_jax.io.metrics import MetricsLogger, read_metrics
from seanav_jax.io.policy import load_policy, params_mismatch, save_policy
from seanav_jax.ppo.loop import run_training
from seanav_jax.ppo.train import make_train, num_updates_of, seed_params

ENV = PointGoalEnv()
N_UPDATES = 20
CFG = TrainConfig(
    total_steps=32 * 16 * N_UPDATES, seeds=2, chunk_updates=5,
    ppo=PPOConfig(num_envs=32, unroll=16, num_minibatches=4, epochs=4, lr=1e-3,
                  network=NetworkConfig(hidden=(64, 64), encoder_hidden=(16,), latent=8)),
)


def tree_equal(a, b) -> bool:
    return all(jax.tree.leaves(jax.tree.map(lambda x, y: bool(np.array_equal(np.asarray(x), np.asarray(y))), a, b)))


# The tests that read these module fixtures stay on one xdist worker (the Makefile's
# --dist loadgroup), so that the trainer compiles and the run trains once.
SHARED_RUN = pytest.mark.xdist_group("test_train_full_run")


@pytest.fixture(scope="module")
def trainer():
    chex.clear_trace_counter()
    return make_train(CFG, ENV, max_traces=1)  # train_chunk raises if traced twice


@pytest.fixture(scope="module")
def full_run(trainer, tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("full")
    state = run_training(CFG, ENV, run_dir, trainer=trainer, progress=False, log_every_chunk=False)
    return run_dir, state


# ----------------------------------------------------------------------------- the env


def test_trivial_env_interface():
    env = PointGoalEnv(episode_steps=3)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 4))
    assert isinstance(state.obs, Observation)
    assert state.obs.rays.shape == (4, 2, 8) and state.obs.proprio.shape == (4, 3, 12) and state.obs.goal.shape == (4, 2)
    step = jax.jit(jax.vmap(env.step))
    zero = jnp.zeros((4, env.action_size))
    goal0 = state.obs.goal
    for _ in range(3):
        state, tr = step(state, zero)
    # standing still for 3 steps: truncated, not terminated; next_obs is pre-reset, state.obs is fresh
    assert bool(tr.truncated.all()) and not bool(tr.terminated.any())
    np.testing.assert_allclose(tr.next_obs.goal, goal0, atol=1e-6)
    assert not np.allclose(state.obs.goal, goal0)
    assert set(tr.terms) == {"progress", "reach"} and "episode_success" in tr.metrics
    np.testing.assert_allclose(tr.reward, tr.terms["progress"] + tr.terms["reach"])


# ----------------------------------------------------------------------------- learning


@SHARED_RUN
def test_learns_trivial_env(full_run):
    run_dir, _ = full_run
    rows = read_metrics(run_dir)
    assert len(rows) == CFG.seeds * N_UPDATES
    for seed in range(CFG.seeds):
        mine = [r for r in rows if r["seed"] == seed]
        first, last = mine[:5], mine[-5:]

        def success(rs):
            n = sum(r["env/episodes"] for r in rs)
            return sum(r["env/episode_success"] * r["env/episodes"] for r in rs) / max(n, 1)

        assert success(first) < 0.5, success(first)
        assert success(last) > 0.9, success(last)  # random policy: < 0.2
        assert np.mean([r["reward/mean"] for r in last]) > 0.5 > np.mean([r["reward/mean"] for r in first])
        for r in mine:  # every metric is finite, and the schedule decays
            assert all(math.isfinite(v) for v in r.values())
        np.testing.assert_allclose(mine[0]["ppo/lr"], 1e-3, rtol=1e-6)
        assert mine[-1]["ppo/lr"] < mine[0]["ppo/lr"]
    names = set(rows[0])
    for k in ("loss/policy", "loss/value", "loss/entropy", "loss/l_reg", "loss/l_smth", "loss/total",
              "ppo/approx_kl", "ppo/clip_frac", "ppo/explained_variance", "ppo/grad_norm", "ppo/lr",
              "reward/mean", "reward/progress", "reward/reach", "env/episode_success", "env/distance",
              "env/episodes"):
        assert k in names, k
    assert json.loads((run_dir / "config.json").read_text())["ppo"]["num_envs"] == 32
    assert any((run_dir / "tb").rglob("events.out.tfevents.*"))


def test_adaptive_schedule_learns_and_moves_lr():
    """The KL-adaptive schedule: the lr carried in the state is the one reported, it moves
    away from its start within its bounds, and the trivial env is still learned."""
    cfg = replace(CFG, **{"ppo.lr_schedule": "adaptive", "ppo.lr": 3e-4, "ppo.lr_max": 3e-3})
    tr = make_train(cfg, ENV)
    state, metrics = jax.jit(tr.train)(jax.random.PRNGKey(1))
    lrs = np.asarray(metrics["ppo/lr"])
    assert lrs.shape == (tr.num_updates,)
    np.testing.assert_allclose(lrs[-1], state.lr, rtol=1e-6)
    assert np.all((lrs >= cfg.ppo.lr_min * (1 - 1e-6)) & (lrs <= cfg.ppo.lr_max * (1 + 1e-6)))
    assert np.ptp(lrs) > 1e-4  # the rule acted (a constant lr would be a schedule that does nothing)
    done = np.asarray(metrics["env/episodes"])[-5:]
    succ = np.asarray(metrics["env/episode_success"])[-5:]
    assert np.sum(succ * done) / max(np.sum(done), 1) > 0.9


def test_unknown_lr_schedule_is_a_one_line_error():
    with pytest.raises(ValueError, match="lr_schedule='cosine'; valid: linear, adaptive"):
        replace(CFG, **{"ppo.lr_schedule": "cosine"})


# ----------------------------------------------------------------------------- seeds


@SHARED_RUN
def test_vmap_over_seeds_equals_single_seed_runs(trainer, full_run):
    """Seeds of the chunked, vmapped host loop == train(key) run alone, one scan, no vmap."""
    _, state = full_run
    keys = jax.random.split(jax.random.PRNGKey(0), CFG.seeds)
    single = jax.jit(trainer.train)
    for i in range(CFG.seeds):
        alone, metrics = single(keys[i])
        assert int(alone.update_step) == N_UPDATES and metrics["loss/total"].shape == (N_UPDATES,)
        mine = jax.tree.map(lambda x: x[i], state.params)
        # equal up to float32 rounding: a batched matmul (vmap) rounds differently from a plain one
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5), alone.params, mine)
    a0, _ = single(keys[0])
    assert not np.allclose(a0.params["actor"]["mlp"][0]["w"], state.params["actor"]["mlp"][0]["w"][1])


# ----------------------------------------------------------------------------- resume


@SHARED_RUN
def test_resume_is_bitwise_uninterrupted(trainer, full_run, tmp_path):
    _, full = full_run
    run_dir = tmp_path / "split"
    part = run_training(CFG, ENV, run_dir, trainer=trainer, progress=False, log_every_chunk=False, max_chunks=2)
    assert int(part.update_step[0]) == 10
    with pytest.raises(FileExistsError, match="resume=True"):
        run_training(CFG, ENV, run_dir, trainer=trainer, progress=False)
    done = run_training(CFG, ENV, run_dir, trainer=trainer, progress=False, log_every_chunk=False, resume=True)
    assert tree_equal(done, full)
    rows = read_metrics(run_dir)
    assert [int(r["update"]) for r in rows if r["seed"] == 0] == list(range(1, N_UPDATES + 1))


@SHARED_RUN
def test_corrupted_checkpoint_is_skipped(trainer, full_run, tmp_path):
    _, full = full_run
    run_dir = tmp_path / "corrupt"
    run_training(CFG, ENV, run_dir, trainer=trainer, progress=False, log_every_chunk=False, max_chunks=3)
    ckpts = list_checkpoints(run_dir)
    assert [p.name for p in ckpts] == ["ckpt_000000005.npz", "ckpt_000000010.npz", "ckpt_000000015.npz"]
    data = ckpts[-1].read_bytes()
    ckpts[-1].write_bytes(data[: len(data) // 2])  # a truncated write
    assert not verify_checkpoint(ckpts[-1])
    assert latest_checkpoint(run_dir) == ckpts[-2]
    done = run_training(CFG, ENV, run_dir, trainer=trainer, progress=False, log_every_chunk=False, resume=True)
    assert tree_equal(done, full)
    assert len(read_metrics(run_dir)) == CFG.seeds * N_UPDATES  # rows of the redone chunk not duplicated


@SHARED_RUN
def test_train_chunk_compiles_once(trainer, full_run):
    """Runs of the tests above all went through one trace; a further call at another position too."""
    _, state = full_run
    again, metrics = trainer.train_chunk(state, CFG.chunk_updates)  # max_traces=1 raises if re-traced
    assert int(again.update_step[0]) == N_UPDATES + CFG.chunk_updates
    assert trainer.train_chunk._cache_size() == 1
    assert metrics["reward/mean"].shape == (CFG.seeds, CFG.chunk_updates)


def test_run_length_rounds_up_to_whole_chunks():
    cfg = TrainConfig(total_steps=32 * 16 * 12 + 7, chunk_updates=5, ppo=CFG.ppo)
    assert num_updates_of(cfg) == 15
    assert num_updates_of(TrainConfig(total_steps=1, chunk_updates=4, ppo=CFG.ppo)) == 4


# ----------------------------------------------------------------------------- init from a policy file


@SHARED_RUN
def test_init_from_policy_file_takes_seed_i_mod_s(trainer, tmp_path):
    """A 2-seed policy file into a 3-seed run: run seed i holds the file's seed i mod 2 (0, 1, 0),
    leaf by leaf, log_std included; Adam state, env state and key are a fresh init's."""
    like = jax.eval_shape(trainer.init, jax.random.PRNGKey(0)).params
    rng = np.random.default_rng(3)
    made_up = jax.tree.map(lambda s: rng.normal(size=(2,) + s.shape).astype(np.float32), like)
    # the file's config declares PointGoalEnv's observation sizes, so load_policy rebuilds the same tree
    file_cfg = replace(CFG, **{"env.sensor.n_rays": 8, "env.sensor.ray_history": 2, "env.sensor.proprio_history": 3})
    path = save_policy(tmp_path / "p.npz", made_up, file_cfg, {})
    params, _, _ = load_policy(path)
    assert params_mismatch(params, like) is None
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    state = trainer.init_seeds(keys, seed_params(params, 3))
    fresh = trainer.init_seeds(keys)
    with np.load(path) as z:
        for p, leaf in jax.tree_util.tree_flatten_with_path(state.params)[0]:
            name = "/".join(str(getattr(k, "key", getattr(k, "idx", k))) for k in p)
            for i, j in enumerate((0, 1, 0)):
                np.testing.assert_array_equal(np.asarray(leaf[i]), z[name][j], err_msg=f"{name} seed {i}")
        np.testing.assert_array_equal(np.asarray(state.params["actor"]["log_std"][2]), z["actor/log_std"][0])
    assert not np.array_equal(state.params["actor"]["mlp"][0]["w"], fresh.params["actor"]["mlp"][0]["w"])
    assert tree_equal(state.env_state, fresh.env_state) and tree_equal(state.key, fresh.key)
    assert int(np.max(state.opt_state.count)) == 0
    assert all(not np.any(np.asarray(x)) for x in jax.tree.leaves((state.opt_state.mu, state.opt_state.nu)))
    with pytest.raises(ValueError, match="resume=True or init_params"):  # refused before the run dir is made
        run_training(CFG, ENV, tmp_path / "r", trainer=trainer, resume=True, init_params=seed_params(params, 2))
    assert not (tmp_path / "r").exists()


# ----------------------------------------------------------------------------- io


def test_checkpoint_roundtrip_keep_and_detection(tmp_path):
    tree = {
        "a": np.arange(6, dtype=np.float32).reshape(2, 3),
        "b": (np.int32(7), np.array([True, False])),
        "k": jax.random.key(3),  # typed PRNG key
        "raw": jax.random.PRNGKey(4),
    }
    for step in (1, 2, 3, 4):
        save_checkpoint(tmp_path, step, tree, keep=2)
    assert [p.name for p in list_checkpoints(tmp_path)] == ["ckpt_000000003.npz", "ckpt_000000004.npz"]
    assert not [p for p in (tmp_path / "checkpoints").iterdir() if p.name.endswith(".tmp")]
    path = latest_checkpoint(tmp_path)
    back = load_checkpoint(path, tree)
    np.testing.assert_array_equal(back["a"], tree["a"])
    np.testing.assert_array_equal(jax.random.key_data(back["k"]), jax.random.key_data(tree["k"]))
    np.testing.assert_array_equal(back["raw"], tree["raw"])
    assert back["b"][0].dtype == np.int32
    with pytest.raises(ValueError, match="structure"):
        load_checkpoint(path, {"a": tree["a"]})
    # flip one byte: checksum mismatch -> the older one is the latest good
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    assert latest_checkpoint(tmp_path).name == "ckpt_000000003.npz"
    with pytest.raises(ValueError, match="corrupted"):
        load_checkpoint(path, tree)
    # a missing sidecar (crash between the two writes) also disqualifies a checkpoint
    list_checkpoints(tmp_path)[0].with_suffix(".json").unlink()
    assert latest_checkpoint(tmp_path) is None


def test_metrics_logger_header_and_truncate(tmp_path):
    def row(u, **m):
        return {"update": u, "env_steps": 10 * u, "seed": 0, "wall_time": 0.0, **m}

    with MetricsLogger(tmp_path, tensorboard=False) as log:
        log.log([row(1, b=1.0, a=2.0), row(2, b=3.0, a=4.0), row(3, b=5.0, a=6.0)])
        with pytest.raises(ValueError, match="header"):
            log.log([row(4, c=1.0)])
    with MetricsLogger(tmp_path, tensorboard=False) as log:  # reopened: header kept
        log.truncate(2)
        log.log([row(3, a=7.0, b=8.0)])
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0]
    assert header == "update,env_steps,seed,wall_time,a,b"
    rows = read_metrics(tmp_path)
    assert [r["update"] for r in rows] == [1, 2, 3] and rows[-1]["a"] == 7.0
