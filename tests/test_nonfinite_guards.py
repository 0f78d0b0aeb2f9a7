"""Non-finite values never reach the optimiser: the env ends and counts a world whose action,
state or observation goes non-finite and clips runaway actions; PPO drops non-finite samples
and skips (then refuses) non-finite gradients. Each test injects the fault the issue saw."""

from __future__ import annotations

import json
import math

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tensordict import TensorDict

from pgmt.envs import EnvConfig, RandomizationConfig, TrackingEnv
from pgmt.motion.library import MotionLibrary
from pgmt.motion.process import process_clip
from pgmt.motion.testing import synthetic_raw_clip
from pgmt.rl.checkpoint import load_checkpoint
from pgmt.rl.config import PPOConfig, TrainerConfig
from pgmt.rl.ppo import PPOUpdate
from pgmt.rl.toy import ToyReachEnv, make_toy_actor_critic
from pgmt.rl.trainer import Trainer, latest_checkpoint
from pgmt.runconfig import conf_dir, parse
from pgmt.stages import run

N = 4


@pytest.fixture(scope="module")
def motions() -> MotionLibrary:
    clip = synthetic_raw_clip(num_frames=300, name="walk", speed=0.4, yaw_rate=0.3, joint_amp=0.1)
    return MotionLibrary([process_clip(clip)])


def _env(motions, sync_free: bool) -> TrackingEnv:
    cfg = EnvConfig(num_envs=N, randomization=RandomizationConfig(enabled=False),
                    adaptive_sampling=False)  # fmt: skip
    env = TrackingEnv(cfg, motions)
    env.sync_free = sync_free
    return env


def _step(env, td, action):
    td["action"] = action
    _, td = env.step_and_maybe_reset(td)
    return td


@pytest.mark.parametrize("sync_free", [False, True], ids=["indices", "masks"])
def test_a_nan_action_ends_and_counts_its_world_only(motions, sync_free):
    env = _env(motions, sync_free)
    td = env.reset()
    for _ in range(3):
        td = _step(env, td, torch.zeros(N, 29))
    env.episode_stats()  # start counting here
    steps_before = env.step_count.clone()
    action = torch.zeros(N, 29)
    action[2, 5] = math.nan
    td["action"] = action
    out, td = env.step_and_maybe_reset(td)
    done = out["next", "done"].squeeze(-1)
    assert done.tolist() == [False, False, True, False]
    assert bool(out["next", "terminated"][2])
    assert env.step_count[2] == 0 and torch.equal(env.step_count[[0, 1, 3]], steps_before[[0, 1, 3]] + 1)
    for key, value in td["obs"].items():  # the reset world's first observation is finite
        assert torch.isfinite(value).all(), key
    assert torch.isfinite(env.sim.qpos).all() and torch.isfinite(env.prev_action).all()
    stats = env.episode_stats()
    assert stats["env/nonfinite_worlds"] == 1.0
    assert env.episode_stats()["env/nonfinite_worlds"] == 0.0  # counted once, then cleared


@pytest.mark.parametrize("sync_free", [False, True], ids=["indices", "masks"])
def test_a_runaway_action_is_clipped_and_reported(motions, sync_free):
    env = _env(motions, sync_free)
    td = env.reset()
    env.episode_stats()
    action = torch.zeros(N, 29)
    action[1] = 1e6
    out, td = env.step_and_maybe_reset(TensorDict({**td.to_dict(), "action": action}, [N]))
    clip = env.cfg.action_clip
    assert torch.equal(env.prev_action[1], torch.full((29,), clip))  # what the env applied
    assert torch.isfinite(out["next", "reward"]).all()
    assert float(out["next", "reward"][1].abs().max()) < 1e5  # was -2.9e10 unclipped
    stats = env.episode_stats()
    assert stats["env/clipped_action_fraction"] == pytest.approx(29 / (N * 29))
    assert stats["env/nonfinite_worlds"] == 0.0


def test_a_non_finite_observation_ends_its_world_at_the_next_step():
    """A reference frame with NaN joint velocities (clip 1): the env that starts on it never
    shows the NaN to the policy and ends at its next step."""
    clips = [synthetic_raw_clip(num_frames=300, name=n, speed=0.4, yaw_rate=0.3, joint_amp=0.1)
             for n in ("ok", "bad")]  # fmt: skip
    lib = MotionLibrary([process_clip(c) for c in clips])
    lib.joint_vel[int(lib.offsets[1]):] = math.nan
    cfg = EnvConfig(num_envs=N, randomization=RandomizationConfig(enabled=False),
                    adaptive_sampling=False)  # fmt: skip
    env = TrackingEnv(cfg, lib)
    env.set_episode_specs(torch.arange(N), torch.tensor([0, 0, 0, 1]), torch.zeros(N),
                          torch.arange(N))  # fmt: skip
    td = env.reset()
    for key, value in td["obs"].items():
        assert torch.isfinite(value).all(), key
    env.episode_stats()
    td["action"] = torch.zeros(N, 29)
    out, td = env.step_and_maybe_reset(td)
    assert out["next", "terminated"].squeeze(-1).tolist() == [False, False, False, True]
    assert env.episode_stats()["env/nonfinite_worlds"] == 1.0


def _toy_update(**cfg) -> tuple[PPOUpdate, TensorDict, torch.nn.Module]:
    torch.manual_seed(0)
    env = ToyReachEnv(8, seed=0)
    actor, critic = make_toy_actor_critic(env)
    ppo = PPOUpdate(actor, critic, PPOConfig(**cfg), env.reward_groups, len(env.reward_groups))
    with torch.no_grad():
        batch = env.rollout(6, actor, break_when_any_done=False)  # [8, 6]
    return ppo, batch, torch.nn.ModuleList([actor, critic])


def test_ppo_drops_non_finite_samples_and_keeps_the_model_finite():
    ppo, batch, model = _toy_update()
    batch["next", "reward"][0, 2] = math.nan
    batch["action"][3, 1] = math.nan
    metrics = ppo.compute_advantage(batch)
    # the NaN reward poisons env 0's advantages up to it through GAE (3 samples), the action one
    assert metrics["ppo/dropped_samples"] == 4
    assert torch.isfinite(batch["advantage"]).all()
    ppo.update(batch)
    assert all(torch.isfinite(p).all() for p in model.parameters())


def test_ppo_skips_non_finite_gradients_then_stops():
    ppo, batch, model = _toy_update(num_epochs=2, num_minibatches=2, max_nonfinite_steps=3)
    param = next(p for p in model.parameters() if p.requires_grad)
    handle = param.register_hook(lambda g: torch.full_like(g, math.nan))
    ppo.compute_advantage(batch)
    before = [p.detach().clone() for p in model.parameters()]
    with pytest.raises(RuntimeError, match="3 PPO steps in a row had a non-finite"):
        ppo.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(before, model.parameters(), strict=True))
    ppo, batch, model = _toy_update(num_epochs=1, num_minibatches=2, max_nonfinite_steps=3)
    ppo.compute_advantage(batch)
    param = next(p for p in model.parameters() if p.requires_grad)
    handle.remove()
    calls = {"n": 0}

    def first_only(g):
        calls["n"] += 1
        return torch.full_like(g, math.nan) if calls["n"] == 1 else g

    param.register_hook(first_only)
    metrics = ppo.update(batch)
    assert metrics["ppo/skipped_steps"] == 1
    assert all(torch.isfinite(p).all() for p in model.parameters())


@pytest.mark.slow
def test_training_survives_a_nan_and_a_runaway_action(tmp_path, monkeypatch):
    """The issue's fault, end to end: one NaN action in one env and one 1e6 action in another
    during a real (tiny) stage-1 run. Today's code made every model tensor NaN after the next
    update; here the checkpoint stays finite and the metrics show both faults."""
    calls = {"n": 0}
    original = TrackingEnv._step

    def faulty(self, tensordict):
        calls["n"] += 1
        action = tensordict.get("action")
        if calls["n"] == 3:
            action[0, 0] = math.nan  # the collector's own tensor: the rollout stores it too
        if calls["n"] == 5:
            action[1] = 1e6
        return original(self, tensordict)

    monkeypatch.setattr(TrackingEnv, "_step", faulty)
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        hcfg = compose(config_name="config", overrides=[
            "train=smoke", "iteration_cap=3", f"cache_dir={tmp_path / 'cache'}",
        ])  # fmt: skip
    run(parse(OmegaConf.to_container(hcfg, resolve=False)), tmp_path)
    records = [json.loads(ln) for ln in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert sum(r["env/nonfinite_worlds"] for r in records) >= 1
    assert max(r["env/clipped_action_fraction"] for r in records) > 0
    assert sum(r["ppo/dropped_samples"] for r in records) >= 1
    assert all(r["ppo/value_loss"] is not None and math.isfinite(r["ppo/value_loss"])
               for r in records)  # fmt: skip
    state = load_checkpoint(latest_checkpoint(tmp_path))
    assert all(torch.isfinite(v).all() for v in state["model"].values())


def test_trainer_logs_the_guards_counters(tmp_path):
    env = ToyReachEnv(8, seed=0)
    actor, critic = make_toy_actor_critic(env)
    trainer = Trainer(env, actor, critic, PPOConfig(), TrainerConfig(loggers=["jsonl"], progress_bar=False,
                      steps_per_env=4), tmp_path)  # fmt: skip
    record = trainer.iterate()
    assert record["ppo/dropped_samples"] == 0 and record["ppo/skipped_steps"] == 0
