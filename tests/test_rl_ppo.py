"""PPO update: it learns the toy task, a sign-flipped update does not, shared trunks, losses."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

import pgmt.rl.ppo as ppo_module
from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.ppo import PPOUpdate
from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic
from pgmt.rl.trainer import Trainer


@pytest.fixture(autouse=True)
def _one_thread():
    """Small tensors: one thread is fastest on the shared CI cores."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


LEARNING_MARGIN = 7.0  # summed 'track' reward per 32-step episode


def _evaluate(policy) -> float:
    """Mean over 256 fixed episodes of the summed 'track' reward of the mean action."""
    env = ToyReachEnv(256, seed=123)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        td = env.rollout(env.horizon, policy, break_when_any_done=False)
    return td["next", "reward"][..., 0].sum(-1).mean().item()


def _train_toy(tmp_path, iterations: int = 20) -> tuple[float, float]:
    torch.manual_seed(0)
    env = ToyReachEnv(64, seed=0)
    actor, critic = make_toy_actor_critic(env)
    cfg = TrainerConfig(seed=0, loggers=["jsonl"], progress_bar=False)
    trainer = Trainer(env, actor, critic, PPOConfig(), cfg, tmp_path)
    before = _evaluate(trainer.policy())
    for _ in range(iterations):
        trainer.iterate()
    return before, _evaluate(trainer.policy())


@pytest.mark.slow
def test_ppo_improves_toy_return(tmp_path):
    # Measured (seeds 0-3): 6-10 before, 15-21 after 20 iterations (gain 8-14); a sign-flipped
    # update ends near -15 (gain about -20), a no-op update keeps a gain of 0.
    before, after = _train_toy(tmp_path)
    assert after - before > LEARNING_MARGIN, (before, after)


@pytest.mark.slow
def test_flipped_advantage_fails_the_learning_criterion(tmp_path, monkeypatch):
    original = ppo_module.normalize_and_combine
    monkeypatch.setattr(ppo_module, "normalize_and_combine", lambda *a, **k: -original(*a, **k))
    before, after = _train_toy(tmp_path)
    assert not after - before > LEARNING_MARGIN, (before, after)


def _rollout(env, actor, steps: int):
    """Sampled (not mean) actions, as the collector takes them."""
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        return env.rollout(steps, actor, break_when_any_done=False)


def _ppo(actor, critic, env, **overrides) -> PPOUpdate:
    cfg = PPOConfig(**overrides)
    return PPOUpdate(actor, critic, cfg, env.reward_groups, num_value_heads=2)


def test_shared_trunk_receives_policy_and_value_gradients():
    torch.manual_seed(0)
    env = ToyReachEnv(16, seed=0)
    actor, critic = make_toy_actor_critic(env)
    trunk = actor.module[0].module[0]  # the shared TensorDictModule
    assert critic.module[0] is trunk
    ppo = _ppo(actor, critic, env)
    trunk_params = list(trunk.parameters())
    # one parameter list, no duplicates of the shared trunk
    assert len({id(p) for p in ppo.params}) == len(ppo.params)
    assert all(any(p is q for q in ppo.params) for p in trunk_params)

    td = _rollout(env, actor, 6)
    ppo.compute_advantage(td)
    flat = td.reshape(-1)
    out = ppo.loss(flat)
    policy_part = out["loss_objective"] + out["loss_entropy"]
    g_policy = torch.autograd.grad(policy_part, trunk_params, retain_graph=True)
    g_value = torch.autograd.grad(out["loss_critic"], trunk_params, retain_graph=True)
    g_total = torch.autograd.grad(policy_part + out["loss_critic"], trunk_params)
    for gp, gv, gt in zip(g_policy, g_value, g_total, strict=True):
        assert gp.abs().sum() > 0 and gv.abs().sum() > 0
        torch.testing.assert_close(gt, gp + gv)
    before = [p.detach().clone() for p in trunk_params]
    ppo.update(td)
    assert any(not torch.equal(b, p) for b, p in zip(before, trunk_params, strict=True))


def test_critic_head_runs_the_shared_trunk_once_with_the_same_gradients():
    torch.manual_seed(3)
    env = ToyReachEnv(16, seed=3)
    actor, critic = make_toy_actor_critic(env)
    head = critic.module[1]  # reads "hidden" (written by the actor) and privileged
    two_calls = _ppo(actor, critic, env)
    one_call = PPOUpdate(actor, critic, PPOConfig(), env.reward_groups, 2, critic_head=head)
    td = _rollout(env, actor, 6)
    two_calls.compute_advantage(td)
    flat = td.reshape(-1)
    assert "hidden" not in one_call._loss_in_keys  # never a stale copy from the batch
    calls = []
    trunk = actor.module[0].module[0]
    hook = trunk.register_forward_hook(lambda *args: calls.append(1))
    params = two_calls.params
    assert {id(p) for p in one_call.params} == {id(p) for p in params}
    results = []
    for ppo in (two_calls, one_call):
        calls.clear()
        mb = flat.select(*ppo._loss_in_keys, "state_value", "advantage", "value_target")
        mb = mb.update(flat.select("action", "action_log_prob"))
        out = ppo.loss(mb)
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        results.append((len(calls), total, torch.autograd.grad(total, params)))
    hook.remove()
    assert results[0][0] == 2 and results[1][0] == 1
    torch.testing.assert_close(results[1][1], results[0][1])
    for g1, g2 in zip(results[1][2], results[0][2], strict=True):
        torch.testing.assert_close(g1, g2)


def test_value_loss_is_sum_over_heads_of_mse():
    torch.manual_seed(1)
    env = ToyReachEnv(8, seed=1)
    actor, critic = make_toy_actor_critic(env)
    ppo = _ppo(actor, critic, env, value_loss_coeff=0.5)
    td = _rollout(env, actor, 5)
    ppo.compute_advantage(td)
    flat = td.reshape(-1)
    flat.set("value_target", flat["value_target"] + torch.randn_like(flat["value_target"]))
    out = ppo.loss(flat)
    with torch.no_grad():
        value = critic(flat.copy())["state_value"]  # [M, 2]; equals the stored old value
    expected = 0.5 * (value - flat["value_target"]).pow(2).mean(0).sum()
    torch.testing.assert_close(out["loss_critic"], expected)


def test_adaptive_lr_follows_kl():
    env = ToyReachEnv(4)
    actor, critic = make_toy_actor_critic(env)
    ppo = _ppo(actor, critic, env, lr=1e-3, desired_kl=0.01, lr_min=1e-5, lr_max=2e-3)
    ppo._adapt_lr(0.03)  # > 2 * desired: / 1.5
    assert ppo.lr == pytest.approx(1e-3 / 1.5)
    ppo._adapt_lr(0.01)  # within [desired/2, 2 desired]: unchanged
    assert ppo.lr == pytest.approx(1e-3 / 1.5)
    ppo._adapt_lr(0.001)  # < desired / 2: * 1.5
    assert ppo.lr == pytest.approx(1e-3)
    ppo._adapt_lr(0.001)
    ppo._adapt_lr(0.001)
    assert ppo.lr == pytest.approx(2e-3)  # clipped at lr_max
    assert ppo.optimizer.param_groups[0]["lr"] == pytest.approx(2e-3)


def test_first_minibatch_ratio_is_one_with_normalised_observations(tmp_path):
    # The collector acts on normalised observations; the update must see the same inputs,
    # so before any step the importance ratio is exactly 1 (a stale normaliser breaks this).
    torch.manual_seed(0)
    env = ToyReachEnv(32, seed=0)
    actor, critic = make_toy_actor_critic(env)
    cfg = TrainerConfig(seed=0, loggers=["jsonl"], progress_bar=False, steps_per_env=8)
    trainer = Trainer(env, actor, critic, PPOConfig(), cfg, tmp_path)
    trainer.iterate()  # moves the normaliser statistics away from (0, 1)
    assert trainer.normalizer.count(("obs", "proprio")) > 0
    data = next(trainer._collector_iter)
    ppo = trainer.ppo
    assert "loc" not in data.keys()  # the rollout keeps only the action and its log-prob
    loc = trainer.actor(ppo.input_transform(data.copy()))["loc"]
    assert not torch.allclose(data["action"], loc)  # the collector samples actions
    batch = data.copy()
    trainer.ppo.compute_advantage(batch, final_obs=trainer._final_obs())  # normalises chunks
    out = ppo.loss(ppo.input_transform(batch.reshape(-1)))  # what an update minibatch sees
    torch.testing.assert_close(out["mean_ratio"], torch.tensor(1.0))
    assert out["clip_fraction"] == 0
    out_raw = ppo.loss(batch.reshape(-1))  # un-normalised inputs: a different policy
    assert (out_raw["mean_ratio"] - 1.0).abs() > 1e-3
    # the values for GAE came from normalised inputs as well
    normalised = ppo.input_transform(batch.reshape(-1))
    torch.testing.assert_close(
        batch.get("state_value").reshape(-1, batch.get("state_value").shape[-1]),
        trainer.critic(normalised.select(*trainer.critic.in_keys)).get("state_value"),
    )


def test_rejects_critic_width_that_matches_no_mode():
    env = ToyReachEnv(4)
    actor, critic = make_toy_actor_critic(env, num_values=3)
    with pytest.raises(ValueError, match="value heads"):
        PPOUpdate(actor, critic, PPOConfig(), env.reward_groups, num_value_heads=3)
    with pytest.raises(ValueError, match="group_advantage_weights"):
        PPOUpdate(
            actor, critic, PPOConfig(group_advantage_weights={"nope": 1.0}), env.reward_groups, 2
        )
    with pytest.raises(ValueError, match="split critic"):
        PPOUpdate(
            actor, critic, PPOConfig(group_advantage_weights={"track": 2.0}), env.reward_groups, 1
        )


def test_group_weights_scale_the_combined_advantage():
    env = ToyReachEnv(8, seed=2)
    actor, critic = make_toy_actor_critic(env)
    torch.manual_seed(2)
    td = _rollout(env, actor, 6)
    plain, weighted = td.clone(), td.clone()
    _ppo(actor, critic, env).compute_advantage(plain)
    _ppo(actor, critic, env, group_advantage_weights={"effort": 0.0}).compute_advantage(weighted)
    track = plain["value_target"][..., :1] - plain["state_value"][..., :1]
    expected = (track - track.mean()) / (track.std(correction=0) + 1e-8)
    torch.testing.assert_close(weighted["advantage"], expected)
    assert not torch.allclose(plain["advantage"], weighted["advantage"])


def test_batch_must_be_n_by_t():
    env = ToyReachEnv(4)
    actor, critic = make_toy_actor_critic(env)
    with pytest.raises(ValueError, match=r"\[N, T\]"):
        _ppo(actor, critic, env).compute_advantage(TensorDict({}, batch_size=[4]))


def test_compact_rollout_gives_the_advantages_of_the_full_one(tmp_path):
    """Without the stored ("next", obs), a step's next observation is the next step's root one
    and the last step's the collector's carrier: GAE comes out the same."""
    torch.manual_seed(0)
    env = ToyReachEnv(16, seed=0)
    actor, critic = make_toy_actor_critic(env)
    cfg = TrainerConfig(
        seed=0, loggers=["jsonl"], progress_bar=False, steps_per_env=40, compact_rollout=False
    )  # fmt: skip  (horizon 32: some episodes end)
    trainer = Trainer(env, actor, critic, PPOConfig(), cfg, tmp_path)
    trainer._make_collector()
    data = next(trainer._collector_iter)
    assert data["next", "done"].any() and (~data["next", "done"]).any()
    final = trainer._collector._carrier.copy()
    full = data.copy()
    trainer.ppo.compute_advantage(full)
    obs_keys = [k for k in data["next"].keys(True, True) if k[0] == "obs" or k == "obs"]
    compact = data.exclude(*[("next", *k) if isinstance(k, tuple) else ("next", k)
                             for k in obs_keys])  # fmt: skip
    assert not [
        k for k in compact.keys(True, True) if isinstance(k, tuple) and k[:2] == ("next", "obs")
    ]
    trainer.ppo.compute_advantage(compact, final_obs=final)
    for key in ("state_value", "advantage", "value_target"):
        torch.testing.assert_close(compact[key], full[key], rtol=0, atol=1e-6, msg=key)
    # a wrong final observation changes the last step's targets: the carrier is really used
    wrong = final.clone().apply(lambda x: x + 1.0 if x.is_floating_point() else x)
    trainer.ppo.compute_advantage(compact, final_obs=wrong)
    live = ~data["next", "done"][:, -1].squeeze(-1)
    assert (compact["value_target"][live, -1] - full["value_target"][live, -1]).abs().max() > 1e-4


def _toy_trainer(tmp_path, micro_batches: int) -> Trainer:
    torch.manual_seed(0)
    env = ToyReachEnv(30, seed=0)
    actor, critic = make_toy_actor_critic(env)
    cfg = TrainerConfig(seed=0, loggers=["jsonl"], progress_bar=False, steps_per_env=8)
    return Trainer(env, actor, critic, PPOConfig(micro_batches=micro_batches), cfg, tmp_path)


def test_micro_batches_accumulate_the_minibatch_gradient(tmp_path):
    """A minibatch split into uneven chunks (60 samples into 7) gives the gradient and the
    metrics of the whole minibatch (unweighted chunk losses would give 7x the gradient); a
    whole iteration with chunks ends at the parameters of one without."""
    grads, means = [], []
    for k in (1, 7):
        trainer = _toy_trainer(tmp_path / f"grad{k}", k)
        trainer._make_collector()
        data = next(trainer._collector_iter)
        ppo = trainer.ppo
        ppo.compute_advantage(data, final_obs=trainer._final_obs())
        flat = data.reshape(-1)
        index = torch.randperm(flat.numel(), generator=torch.Generator().manual_seed(0))[:60]
        ppo.optimizer.zero_grad(set_to_none=True)
        step, ratio = ppo._accumulate_gradients(flat, index, ("clip_fraction", "loss_critic"))
        grads.append([p.grad.clone() for p in ppo.params])
        means.append(torch.cat([step, ratio.reshape(1)]))
    for whole, split in zip(*grads, strict=True):
        torch.testing.assert_close(split, whole, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(means[1], means[0], rtol=1e-5, atol=1e-7)
    runs = []
    for k in (1, 7):
        trainer = _toy_trainer(tmp_path / f"iter{k}", k)
        metrics = trainer.iterate()
        runs.append((metrics, [p.detach().clone() for p in trainer.ppo.params]))
    (m1, p1), (m7, p7) = runs
    for a, b in zip(p1, p7, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-6)
    assert m7["ppo/approx_kl"] == pytest.approx(m1["ppo/approx_kl"], rel=1e-3, abs=1e-7)
    with pytest.raises(ValueError, match="micro_batches=200 chunks"):
        _toy_trainer(tmp_path / "too_many", 200).iterate()
