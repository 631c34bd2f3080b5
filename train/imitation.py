"""The supervised fits of ``train/guided.py``'s imitation: Adam on a minibatch loss, the per-joint label scale of
``--bc-normalize``, the policy's mean action as DAgger's student, and the critic's fit to Monte-Carlo returns."""

from __future__ import annotations

from collections import deque

import numpy as np


#: Smallest per-joint label scale of ``--bc-normalize`` (agent units): a joint whose labels hardly vary is not
#: fitted more closely than 1 % of its box.
BC_SCALE_FLOOR = 0.01


def fit(params, loss_fn, n: int, steps: int, batch: int, lr: float, seed: int, cosine: bool = False) -> float:
    """Adam on ``loss_fn(index tensor)``: ``steps`` minibatches of ``batch`` from shuffled passes over ``n``
    samples, the learning rate ``lr`` constant or (``cosine``) annealed to 0; the mean loss of the last
    ``ceil(n / batch)`` minibatches (about one pass)."""
    import torch

    opt = torch.optim.Adam(params, lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps) if cosine else None
    gen = torch.Generator().manual_seed(seed)
    recent: deque[tuple[float, int]] = deque(maxlen=-(-n // batch))  # (loss, minibatch size) of the last pass
    done = 0
    while done < steps:
        perm = torch.randperm(n, generator=gen)
        for i in range(0, n, batch):
            if done == steps:
                break
            idx = perm[i : i + batch]
            loss = loss_fn(idx)
            opt.zero_grad()
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            recent.append((loss.item(), len(idx)))
            done += 1
    return sum(v * k for v, k in recent) / sum(k for _, k in recent) if recent else float("nan")


def bc_scale(labels: np.ndarray) -> np.ndarray:
    """(nu,) per-joint scale of ``--bc-normalize``: the std of the (M, nu) teacher labels (agent units), at least
    :data:`BC_SCALE_FLOOR`."""
    return np.maximum(np.asarray(labels, dtype=np.float64).std(axis=0), BC_SCALE_FLOOR)


def mean_action(policy):
    """``obs (obs_dim,) -> policy's mean action (act_dim,)``, agent units, float64, without gradients: the student
    of DAgger and of the critic fit."""
    import torch

    def act(obs):
        with torch.no_grad():
            t = torch.as_tensor(obs[None], dtype=torch.float32)
            return policy.get_distribution(t).distribution.mean.numpy()[0].astype(float)

    return act


def fit_critic(policy, spec, student, targets: np.ndarray, rng: np.random.Generator, args) -> float:
    """Fit ``policy``'s value network to Monte-Carlo returns (gamma = 1 returns-to-go of the scaled training
    reward) of ``student`` (``obs -> agent action``) in ``args.critic_episodes`` noise-free episodes, cycling
    over ``targets`` ((n, 3) m), even when PPO's episodes carry the trial noise: the critic's starting values
    only; ``args`` gives ``critic_episodes``, ``bc_batch`` and ``seed`` (:class:`train.guided.Args`). Returns the
    fit's final mean squared error (reward units squared)."""
    import torch

    env = spec.make_env(monitor=False, scale_reward=True)
    obs_c, ret_c = [], []
    for e in range(args.critic_episodes):
        obs, _ = env.reset(seed=int(rng.integers(2**31)), options={"target": targets[e % len(targets)]})
        ep_o, ep_r, done = [], [], False
        while not done:
            ep_o.append(obs.copy())
            obs, rew, done, _, _ = env.step(student(obs).astype(np.float32))
            ep_r.append(rew)
        obs_c += ep_o
        ret_c += list(np.cumsum(ep_r[::-1])[::-1])  # gamma = 1 returns-to-go
    Oc = torch.as_tensor(np.array(obs_c), dtype=torch.float32)
    Rc = torch.as_tensor(np.array(ret_c), dtype=torch.float32)
    vparams = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())
    value_hidden = getattr(policy.features_extractor, "value", None)  # an ensemble's (train.ensemble)
    if value_hidden is not None:
        vparams = list(value_hidden.parameters()) + vparams

    def v_loss(idx):
        return ((policy.predict_values(Oc[idx]).squeeze(-1) - Rc[idx]) ** 2).mean()

    return fit(vparams, v_loss, len(Oc), 50 * -(-len(Oc) // args.bc_batch), args.bc_batch, 1e-3, args.seed)
