"""The base tier through Brax's Env interface and its own wrappers."""
import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers.training import wrap

from seanav_jax.config import EnvConfig
from seanav_jax.envs.brax_env import BraxNavEnv


def test_brax_wrappers_accept_the_env_and_step_it():
    env = BraxNavEnv(EnvConfig(episode_s=0.1))  # 5 steps, so the auto-reset wrapper fires
    wrapped = wrap(env, episode_length=1000, action_repeat=1)
    state = jax.jit(wrapped.reset)(jax.random.split(jax.random.PRNGKey(0), 2))
    assert state.obs.shape == (2, env.observation_size) == (2, 5 * 31 + 10 * 12 + 2)
    step = jax.jit(wrapped.step)
    dones = []
    for _ in range(6):
        state = step(state, jnp.full((2, 3), 0.3))
        dones.append(np.asarray(state.done))
        assert np.all(np.isfinite(state.obs)) and state.reward.shape == (2,)
    assert np.asarray(dones)[4].all()  # truncated at 0.1 s = 5 steps
    # The auto-reset restarted the episode itself, not only its observation: step 5 ran in a
    # fresh episode (step counter 1), its state and observation agreeing.
    nav = state.pipeline_state
    np.testing.assert_array_equal(nav.step, [1, 1])
    np.testing.assert_array_equal(state.obs[:, -2:], nav.obs.goal)
    assert float(state.info["truncation"].max()) in (0.0, 1.0)
    assert {"r_guide", "r_collision", "collision"} <= set(state.metrics)
