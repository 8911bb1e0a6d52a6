"""Hand-written PPO: networks, Adam, GAE, losses (PPO + Eq. 3 + Eq. 4), the compiled trainer, the host loop."""
from seanav_jax.ppo.train import Trainer, TrainState, make_train, num_updates_of

__all__ = ["Trainer", "TrainState", "make_train", "num_updates_of", "run_training"]


def __getattr__(name):  # the host loop pulls in tqdm and io; import it on first use
    if name == "run_training":
        from seanav_jax.ppo.loop import run_training

        return run_training
    raise AttributeError(name)
