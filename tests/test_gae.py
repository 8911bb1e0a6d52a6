"""GAE against a plain Python loop, with terminations and truncations kept apart."""
import numpy as np
import jax.numpy as jnp

from seanav_jax.ppo.gae import gae


def gae_loop(r, v, v_next, term, trunc, gamma, lam):
    T, N = r.shape
    adv = np.zeros((T, N))
    for n in range(N):
        a_next = 0.0
        for t in reversed(range(T)):
            boot = 0.0 if term[t, n] else gamma * v_next[t, n]
            delta = r[t, n] + boot - v[t, n]
            cont = 0.0 if (term[t, n] or trunc[t, n]) else 1.0
            a_next = delta + gamma * lam * cont * a_next
            adv[t, n] = a_next
    return adv, adv + v


def test_gae_matches_loop():
    rng = np.random.default_rng(0)
    T, N = 12, 5
    r = rng.normal(size=(T, N))
    v = rng.normal(size=(T, N))
    v_next = rng.normal(size=(T, N))
    term = rng.random((T, N)) < 0.15
    trunc = (rng.random((T, N)) < 0.15) & ~term
    term[3, 0] = True  # a known termination ...
    trunc[7, 0] = True  # ... and a truncation in env 0
    adv, ret = gae(jnp.asarray(r, jnp.float32), jnp.asarray(v, jnp.float32), jnp.asarray(v_next, jnp.float32),
                   jnp.asarray(term), jnp.asarray(trunc), 0.99, 0.95)
    adv_ref, ret_ref = gae_loop(r, v, v_next, term, trunc, 0.99, 0.95)
    np.testing.assert_allclose(adv, adv_ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ret_ref, rtol=1e-5, atol=1e-5)


def test_termination_vs_truncation_by_hand():
    # one env, two steps; gamma=0.5, lam=1
    r = jnp.array([[1.0], [2.0]])
    v = jnp.array([[0.0], [0.0]])
    v_next = jnp.array([[10.0], [4.0]])
    f = jnp.array([[False], [False]])
    # terminated at t=0: no bootstrap, trace cut: A0 = 1
    adv, _ = gae(r, v, v_next, jnp.array([[True], [False]]), f, 0.5, 1.0)
    np.testing.assert_allclose(adv[:, 0], [1.0, 2.0 + 0.5 * 4.0])
    # truncated at t=0: bootstrap V(s'_0)=10, trace cut: A0 = 1 + 0.5*10 = 6
    adv, _ = gae(r, v, v_next, f, jnp.array([[True], [False]]), 0.5, 1.0)
    np.testing.assert_allclose(adv[:, 0], [6.0, 4.0])
    # neither: A1 = 2 + 2 = 4, A0 = 1 + 0.5*10 + 0.5*4 = 8
    adv, ret = gae(r, v, v_next, f, f, 0.5, 1.0)
    np.testing.assert_allclose(adv[:, 0], [8.0, 4.0])
    np.testing.assert_allclose(ret, adv + v)
