"""Hand-written Adam against the textbook update, global-norm clipping, the LR schedules."""
import jax
import jax.numpy as jnp
import numpy as np

from seanav_jax.ppo.adam import adam_init, adam_update, clip_by_global_norm, kl_adaptive_lr, linear_schedule


def test_adam_three_steps_match_textbook():
    lr, b1, b2, eps = 0.1, 0.9, 0.999, 1e-8
    params = {"w": jnp.array([[1.0, -2.0], [0.5, 3.0]]), "b": [jnp.array([0.1, 0.2, -0.3])]}
    grads_seq = [
        {"w": jnp.array([[0.3, -0.1], [2.0, 0.0]]), "b": [jnp.array([1.0, -1.0, 0.5])]},
        {"w": jnp.array([[-0.2, 0.4], [1.0, 0.1]]), "b": [jnp.array([0.0, 2.0, -0.5])]},
        {"w": jnp.array([[0.1, 0.1], [-3.0, 0.2]]), "b": [jnp.array([0.5, 0.5, 0.5])]},
    ]
    # textbook (Kingma & Ba, Algorithm 1) in float64 numpy
    p = {k: np.asarray(v, np.float64) for k, v in [("w", params["w"]), ("b", params["b"][0])]}
    m = {k: np.zeros_like(v) for k, v in p.items()}
    v = {k: np.zeros_like(x) for k, x in p.items()}
    state = adam_init(params)
    for t, g in enumerate(grads_seq, start=1):
        params, state = adam_update(g, state, params, lr, b1, b2, eps)
        for k, gk in (("w", g["w"]), ("b", g["b"][0])):
            gk = np.asarray(gk, np.float64)
            m[k] = b1 * m[k] + (1 - b1) * gk
            v[k] = b2 * v[k] + (1 - b2) * gk**2
            m_hat = m[k] / (1 - b1**t)
            v_hat = v[k] / (1 - b2**t)
            p[k] = p[k] - lr * m_hat / (np.sqrt(v_hat) + eps)
        np.testing.assert_allclose(params["w"], p["w"], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(params["b"][0], p["b"], rtol=1e-5, atol=1e-6)
    assert int(state.count) == 3
    assert jax.tree.structure(params) == jax.tree.structure(state.mu)


def test_clip_by_global_norm():
    g = {"a": jnp.array([3.0, 0.0]), "b": jnp.array([[4.0]])}  # norm 5
    clipped, norm = clip_by_global_norm(g, 1.0)
    np.testing.assert_allclose(norm, 5.0)
    np.testing.assert_allclose(clipped["a"], [0.6, 0.0], rtol=1e-6)
    np.testing.assert_allclose(clipped["b"], [[0.8]], rtol=1e-6)
    same, norm = clip_by_global_norm(g, 10.0)
    np.testing.assert_array_equal(same["a"], g["a"])
    zero, norm = clip_by_global_norm({"a": jnp.zeros(3)}, 1.0)
    assert float(norm) == 0.0 and np.all(np.isfinite(zero["a"]))


def test_linear_schedule():
    assert float(linear_schedule(0, 100, 3e-4, 0.1)) == np.float32(3e-4)
    np.testing.assert_allclose(linear_schedule(50, 100, 3e-4, 0.1), 3e-4 * 0.55, rtol=1e-6)
    np.testing.assert_allclose(linear_schedule(100, 100, 3e-4, 0.1), 3e-5, rtol=1e-6)
    np.testing.assert_allclose(linear_schedule(250, 100, 3e-4, 0.1), 3e-5, rtol=1e-6)


def test_kl_adaptive_lr_rule():
    """rsl_rl's rule with desired_kl 0.01: down by 1.5 above 0.02, up by 1.5 in (0, 0.005)."""
    def f(lr, kl):
        return float(kl_adaptive_lr(lr, kl, 0.01, 1e-5, 1e-2))
    np.testing.assert_allclose(f(3e-4, 0.03), 2e-4, rtol=1e-6)
    np.testing.assert_allclose(f(3e-4, 0.001), 4.5e-4, rtol=1e-6)
    np.testing.assert_allclose(f(3e-4, 0.01), 3e-4, rtol=1e-6)  # inside the band: kept
    np.testing.assert_allclose(f(3e-4, 0.02), 3e-4, rtol=1e-6)  # boundary: kept
    np.testing.assert_allclose(f(3e-4, 0.0), 3e-4, rtol=1e-6)  # the policy has not moved yet
    np.testing.assert_allclose(f(9e-3, 1e-4), 1e-2, rtol=1e-6)  # clipped at lr_max
    np.testing.assert_allclose(f(1.2e-5, 1.0), 1e-5, rtol=1e-6)  # clipped at lr_min
