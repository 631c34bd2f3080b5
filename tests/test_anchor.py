"""train/anchor.py: PPO with a KL penalty toward a frozen reference policy and a bounds penalty on its mean."""

import zipfile

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
import torch  # noqa: E402

from train.anchor import AnchoredPPO  # noqa: E402


def _model(kl_coef, **kw):
    return AnchoredPPO("MlpPolicy", "Pendulum-v1", n_steps=128, batch_size=64, n_epochs=4, learning_rate=3e-3,
                       seed=0, device="cpu", kl_coef=kl_coef, **kw)


def _kl_to_reference(model, obs):
    with torch.no_grad():
        t = torch.as_tensor(obs, dtype=torch.float32)
        d, d0 = model.policy.get_distribution(t).distribution, model.reference.get_distribution(t).distribution
        return float(torch.distributions.kl_divergence(d, d0).sum(-1).mean())


def test_the_penalty_holds_the_policy_near_the_reference(tmp_path):
    obs = np.random.default_rng(0).uniform(-1, 1, size=(256, 3))
    kl = {}
    for beta in (0.0, 30.0):
        torch.manual_seed(0)
        model = _model(beta)
        model.set_reference()
        assert _kl_to_reference(model, obs) == 0.0
        model.learn(1024)
        kl[beta] = _kl_to_reference(model, obs)
        assert model.policy.evaluate_actions.__func__ is type(model.policy).evaluate_actions  # restored
        assert model.ent_coef == 0.0
        if beta:
            logged = model.logger.name_to_value  # the last update's values
            assert logged["train/kl_to_reference"] > 0
            assert logged["train/entropy_loss"] == pytest.approx(beta * logged["train/kl_to_reference"], rel=1e-5)
    assert kl[0.0] > 0 and kl[30.0] < 0.3 * kl[0.0], kl
    model.save(tmp_path / "a.zip")  # a plain PPO file: no reference policy inside
    with zipfile.ZipFile(tmp_path / "a.zip") as z:
        assert "reference" not in z.read("data").decode()


def test_zero_coefficient_is_plain_ppo():
    from stable_baselines3 import PPO

    out = []
    for cls, kw in ((PPO, {}), (AnchoredPPO, {"kl_coef": 0.0})):
        model = cls("MlpPolicy", "Pendulum-v1", n_steps=128, batch_size=64, n_epochs=2, seed=0, device="cpu", **kw)
        if kw:
            model.set_reference()
        model.learn(256)
        out.append(torch.nn.utils.parameters_to_vector(model.policy.parameters()).detach())
    assert torch.equal(out[0], out[1])


def test_bad_coefficients_are_refused():
    with pytest.raises(ValueError, match="kl_coef must be"):
        _model(-1.0)
    with pytest.raises(ValueError, match="kl_coef must be"):
        _model(float("nan"))
    with pytest.raises(ValueError, match="ent_coef must be 0"):
        _model(1.0, ent_coef=0.01)
    with pytest.raises(ValueError, match="bound_coef must be"):
        _model(0.0, bound_coef=-1.0)
    with pytest.raises(ValueError, match="bound_coef > 0 takes"):
        _model(0.0, bound_coef=1.0, ent_coef=0.01)


def test_bounds_penalty_is_the_squared_distance_from_the_box():
    from train.anchor import bounds_penalty

    mean = torch.tensor([[0.3, -0.99, 1.0], [1.5, -1.2, 0.0], [3.0, 0.0, -4.0]])
    got = bounds_penalty(mean, np.array([-1.0, -1.0, -2.0]), np.array([1.0, 1.0, 2.0]))
    assert torch.allclose(got, torch.tensor([0.0, 0.25 + 0.04, 4.0 + 4.0]))


def test_the_bounds_penalty_pulls_a_saturated_mean_back_into_the_box():
    """With every mean far past the box edge, all samples reach the env as the edge action, so the return cannot move
    the mean; with bound_coef > 0 the mean falls toward the box, with 0 it stays where it was (within 0.05)."""
    obs = np.random.default_rng(0).uniform(-1, 1, size=(256, 3))
    moved = {}
    for c in (0.0, 10.0):
        torch.manual_seed(0)
        model = _model(0.0, bound_coef=c)
        with torch.no_grad():
            model.policy.action_net.bias.fill_(6.0)  # Pendulum's box is [-2, 2]: every sample is clipped to +2
            model.policy.log_std.fill_(-2.0)
        t = torch.as_tensor(obs, dtype=torch.float32)
        before = model.policy.get_distribution(t).distribution.mean.detach()
        model.learn(512)
        after = model.policy.get_distribution(t).distribution.mean.detach()
        moved[c] = float((after - before).mean())
        assert model.ent_coef == 0.0
        if c:
            logged = model.logger.name_to_value
            assert logged["train/bounds_penalty"] > 0
            assert logged["train/entropy_loss"] == pytest.approx(c * logged["train/bounds_penalty"], rel=1e-5)
    assert abs(moved[0.0]) < 0.05 and moved[10.0] < -0.5, moved


def test_one_actor_pass_gives_sb3s_values_log_prob_and_the_penalties_gradient():
    """evaluate_with_penalty: values and log_prob bit for bit SB3's evaluate_actions, the penalty β·KL + c·bounds of
    the policy's own distribution, and the loss gradient that of the two-pass form (SB3's pass plus one more actor
    pass for the mean) to float rounding."""
    from train.anchor import bounds_penalty

    torch.manual_seed(0)
    model = _model(0.5, bound_coef=2.0)
    model.set_reference()
    with torch.no_grad():  # move the policy off its reference and part of its means past the box edge [-2, 2]
        for p in model.policy.mlp_extractor.policy_net.parameters():
            p.add_(0.3 * torch.randn_like(p))
        model.policy.action_net.bias.fill_(2.1)
    g = torch.Generator().manual_seed(1)
    obs, act = torch.rand(64, 3, generator=g) * 2 - 1, torch.randn(64, 1, generator=g)
    policy = model.policy

    def grad(loss):
        policy.zero_grad()
        loss.backward()
        return torch.cat([p.grad.flatten() for p in policy.parameters() if p.grad is not None])

    values, log_prob, neg_pen, kl, bound = model.evaluate_with_penalty(obs, act)
    g1 = grad((values.squeeze() ** 2).mean() - log_prob.mean() + neg_pen.mean())
    v0, lp0, _ = policy.evaluate_actions(obs, act)
    dist = policy.get_distribution(obs).distribution
    with torch.no_grad():
        dist_ref = model.reference.get_distribution(obs).distribution
    pen0 = 0.5 * torch.distributions.kl_divergence(dist, dist_ref).sum(-1) + 2.0 * bounds_penalty(dist.mean, -2.0, 2.0)
    g0 = grad((v0.squeeze() ** 2).mean() - lp0.mean() - pen0.mean())
    assert torch.equal(values, v0) and torch.equal(log_prob, lp0)
    torch.testing.assert_close(-neg_pen, pen0.detach(), rtol=1e-6, atol=1e-7)
    assert kl > 0 and bound > 0
    # float32: summing the two paths before or after the backward pass differs in the last bits
    torch.testing.assert_close(g1, g0, rtol=1e-4, atol=1e-6 * float(g0.abs().max()))
