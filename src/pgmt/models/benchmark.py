"""Time the policy: acting (actor forward, no grad) and a PPO-style forward+backward.

    python -m pgmt.models.benchmark --device cuda --num-envs 16384 --stage 2 --terrain glimpse

Prints one line per measurement (machine named by torch) and the parameter counts.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict

from pgmt.models.policy import build_policy, inject_perception


def _obs(n: int, priv_dim: int, k: int, device: str) -> TensorDict:
    return TensorDict(
        {
            "obs": {
                "proprio": torch.randn(n, 96),
                "history": torch.randn(n, 10, 96),
                "reference": torch.randn(n, k, 61),
                "elevation": 0.1 * torch.randn(n, 21, 21),
                "privileged": torch.randn(n, priv_dim),
            }
        },
        batch_size=[n],
    ).to(device)


def _time(fn, device: str, repeats: int) -> float:
    fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / repeats


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--num-envs", type=int, default=4096)
    ap.add_argument("--minibatch", type=int, default=0, help="rows per backward (0: num-envs*24/4)")
    ap.add_argument("--stage", type=int, default=2, choices=(1, 2))
    ap.add_argument("--terrain", default="glimpse")
    ap.add_argument("--priv-dim", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args(argv)

    policy = build_policy(priv_dim=args.priv_dim)
    if args.stage == 2:
        policy = inject_perception(policy, terrain_encoder=args.terrain)
        with torch.no_grad():
            policy.ifm.terrain_gate.fill_(1.0)
    policy = policy.to(args.device)
    k = policy.cfg.num_ref_frames
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu"
    print(f"device {name}; parameters {policy.parameter_counts()}")

    acting = _obs(args.num_envs, args.priv_dim, k, args.device)

    @torch.no_grad()
    def act():
        policy.actor(acting.clone(False))

    t_act = _time(act, args.device, args.repeats)
    print(f"act  N={args.num_envs}: {t_act * 1e3:.2f} ms ({args.num_envs / t_act:.3g} env-steps/s)")

    mb = args.minibatch or args.num_envs * 24 // 4
    batch = _obs(mb, args.priv_dim, k, args.device)

    def train():
        policy.zero_grad(set_to_none=True)
        out = policy.actor(batch.clone(False))
        dist = policy.actor.get_dist(batch.clone(False))
        v = policy.critic(out)["state_value"]
        (dist.log_prob(out["action"].detach()).mean() + v.square().mean()).backward()

    t_train = _time(train, args.device, max(2, args.repeats // 4))
    peak = torch.cuda.max_memory_allocated() / 2**30 if args.device.startswith("cuda") else 0.0
    print(f"fwd+bwd minibatch={mb}: {t_train * 1e3:.1f} ms; peak GPU memory {peak:.2f} GiB")


if __name__ == "__main__":
    main()
