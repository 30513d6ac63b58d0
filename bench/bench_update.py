#!/usr/bin/env python
"""Cost of one SAC update, in one run: (a) TorchRL's SACLoss, (b) saccl's lean Learner, (c) plain PyTorch.

    python bench/bench_update.py                     # 128x128, batch 128, 1 thread, PER weights
    python bench/bench_update.py --hidden 256 --batch 256 --threads 2

All three do the same mathematics (twin Q with targets, auto temperature, PER importance weights as
``sum(w l) / sum(w)``, TD(0) targets masked on ``terminated``, one fused backward, three Adams, soft target
update, TD errors for the priorities) on the same pre-sampled batches of real transitions:

* ``a_sacloss``: TorchRL's ``SACLoss`` (``make_loss`` + ``make_optimizers``: the update before the Learner);
* ``b_learner``: ``Learner.update`` (reads the sampled tensordict, writes ``td_error``, returns metrics);
* ``c_plain``: a compact hand-written reference below (two ``nn.Sequential`` critics, foreach Adam), fed
  with the batches' tensors already extracted.

Sampling and the priority write-back (the same for all three) are timed separately (``sample_prio``).
The variants run interleaved in ``--rounds`` blocks of ``--updates`` steps, so a noisy neighbour hits all of
them alike; medians are over all timed steps. The machine is shared: compare only numbers from one call.
"""

from __future__ import annotations

import argparse
import copy
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import saccl  # noqa: E402, F401 - first: it drops a MUJOCO_GL that mujoco (imported by torchrl) rejects

# isort: split

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch import nn  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp  # noqa: E402

from saccl.agents import (  # noqa: E402
    Learner,
    TwinQ,
    make_actor,
    make_critic,
    make_loss,
    make_optimizers,
)
from saccl.agents.replay import EPISODE_KEY, make_replay_buffer, update_priorities  # noqa: E402
from saccl.training import make_config, make_env  # noqa: E402


class SACLossStep:
    """One update with TorchRL's ``SACLoss`` as ``make_loss`` configures it (the update before the Learner)."""

    def __init__(self, agent_cfg, sac_cfg, actor, obs_spec, act_spec) -> None:
        self.loss, self.target_updater = make_loss(
            sac_cfg, actor, make_critic(agent_cfg, obs_spec, act_spec), act_spec
        )
        self.optim = make_optimizers(sac_cfg, self.loss)

    def update(self, batch) -> None:
        out = self.loss(batch)
        self.optim.zero_grad()
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        self.optim.step()
        self.target_updater.step()


class PlainSAC:
    """Plain-PyTorch SAC update with the same mathematics as ``Learner`` (the reference of issue #14)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, cfg) -> None:
        def mlp(i: int, o: int) -> nn.Sequential:
            return nn.Sequential(
                nn.Linear(i, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, o)
            )

        self.cfg = cfg
        self.actor = mlp(obs_dim, 2 * act_dim)
        self.qs = [mlp(obs_dim + act_dim, 1), mlp(obs_dim + act_dim, 1)]
        self.targets = [copy.deepcopy(q).requires_grad_(False) for q in self.qs]
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.q_params = [p for q in self.qs for p in q.parameters()]
        self.t_params = [p for q in self.targets for p in q.parameters()]
        self.opts = [
            torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, foreach=True),
            torch.optim.Adam(self.q_params, lr=cfg.critic_lr, foreach=True),
            torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr, foreach=True),
        ]
        self.bias = math.log(math.expm1(1.0 - 0.01))  # NormalParamExtractor's biased_softplus_1.0

    def pi(self, obs):
        loc, s = self.actor(obs).chunk(2, -1)
        scale = (F.softplus(s + self.bias) + 0.01).clamp_min(1e-4)
        eps = torch.randn_like(loc)
        x = loc + eps * scale
        log_prob = (-0.5 * eps**2 - scale.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2 * (math.log(2) - x - F.softplus(-2 * x))).sum(-1)
        return torch.tanh(x), log_prob

    def update(self, obs, act, next_obs, reward, terminated, w):
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            na, nlp = self.pi(next_obs)
            nx = torch.cat([next_obs, na], -1)
            next_q = torch.min(self.targets[0](nx), self.targets[1](nx)).squeeze(-1)
            y = reward + self.cfg.gamma * (~terminated) * (next_q - alpha * nlp)
        x = torch.cat([obs, act], -1)
        q1, q2 = (q(x).squeeze(-1) for q in self.qs)
        td_error = torch.max((q1.detach() - y).abs(), (q2.detach() - y).abs())
        loss_q = (w * ((q1 - y) ** 2 + (q2 - y) ** 2)).sum() / w.sum()
        a, log_prob = self.pi(obs)
        for p in self.q_params:  # the actor loss sees the critics as constants
            p.requires_grad_(False)
        xa = torch.cat([obs, a], -1)
        min_q = torch.min(self.qs[0](xa), self.qs[1](xa)).squeeze(-1)
        for p in self.q_params:
            p.requires_grad_(True)
        loss_actor = (w * (alpha * log_prob - min_q)).sum() / w.sum()
        loss_alpha = (w * (-self.log_alpha * (log_prob.detach() - 2.0))).sum() / w.sum()
        for opt in self.opts:
            opt.zero_grad(set_to_none=True)
        (loss_q + loss_actor + loss_alpha).backward()
        for opt in self.opts:
            opt.step()
        with torch.no_grad():
            torch._foreach_lerp_(self.t_params, self.q_params, self.cfg.tau)
        return td_error, torch.stack([loss_q, loss_actor, loss_alpha]).detach().tolist()


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="fixed")
    p.add_argument("--hidden", type=int, default=128)
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--updates", type=int, default=100, help="timed updates per variant and round")
    p.add_argument("--rounds", type=int, default=5)
    return p.parse_args()


def fill_buffer(cfg, env, actor, n: int):
    rb = make_replay_buffer(cfg.replay, cfg.sac.batch_size, generator=torch.Generator().manual_seed(0))
    keys = ["observation", "action", "is_init", EPISODE_KEY] + [
        ("next", k) for k in ("observation", "reward", "done", "terminated", "truncated")
    ]
    td, episode = env.reset(), 0
    for _ in range(n):
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            td = env.step(actor(td))
        td.set(EPISODE_KEY, torch.tensor(episode))
        rb.add(td.select(*keys))
        if bool(td["next", "done"]):
            td, episode = env.reset(), episode + 1
        else:
            td = step_mdp(td)
    return rb


def twin_q_forms(obs_dim: int, act_dim: int, hidden: int, batch: int, n: int = 300) -> dict[str, float]:
    """Forward + backward of the twin critics: stacked weights + baddbmm (TwinQ) against
    ``torch.func.stack_module_state`` + ``vmap(functional_call)``, ms."""
    from torch.func import functional_call, stack_module_state, vmap

    twin = TwinQ(obs_dim + act_dim, (hidden, hidden), "relu")
    nets = [
        nn.Sequential(
            nn.Linear(obs_dim + act_dim, hidden),
            nn.ReLU(),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, 1),
        )
        for _ in range(2)
    ]
    params, buffers = stack_module_state(nets)
    base = copy.deepcopy(nets[0]).to("meta")
    obs, act = torch.randn(batch, obs_dim), torch.randn(batch, act_dim)

    def vmapped():
        x = torch.cat([obs, act], -1)
        return vmap(lambda p, b: functional_call(base, (p, b), (x,)))(params, buffers).squeeze(-1)

    out = {}
    for name, fn in (("bmm", lambda: twin(obs, act)), ("vmap", vmapped)):
        for _ in range(20):
            fn().sum().backward()
        t0 = time.perf_counter()
        for _ in range(n):
            fn().sum().backward()
        out[name] = 1e3 * (time.perf_counter() - t0) / n
    return out


def main() -> int:
    args = parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    over = {"scenario": args.scenario, "agent.hidden_sizes": [args.hidden] * 2, "sac.batch_size": args.batch}
    cfg = make_config(overrides=over)  # the default variant: PER (importance weights), no LSTM
    env = make_env(cfg.scenario, cfg.env, seed=0)
    obs_spec, act_spec = env.observation_spec["observation"], env.action_spec
    obs_dim, act_dim = int(obs_spec.shape[-1]), int(act_spec.shape[-1])

    def actor():
        return make_actor(cfg.agent, obs_spec, act_spec)

    rb = fill_buffer(cfg, env, actor(), max(2000, 8 * args.batch))
    batches = [rb.sample() for _ in range(32)]
    for b in batches:
        b["td_error"] = torch.ones(b.shape)  # the layout after the first update
    plain_in = [
        (b["observation"], b["action"], b["next", "observation"], b["next", "reward"].squeeze(-1),
         b["next", "terminated"].squeeze(-1), b["priority_weight"])
        for b in batches
    ]  # fmt: skip

    variants = {
        "a_sacloss": SACLossStep(cfg.agent, cfg.sac, actor(), obs_spec, act_spec),
        "b_learner": Learner(cfg.agent, cfg.sac, actor(), obs_spec, act_spec),
        "c_plain": PlainSAC(obs_dim, act_dim, args.hidden, cfg.sac),
    }

    def step(name: str, i: int) -> None:
        obj = variants[name]
        if name == "c_plain":
            obj.update(*plain_in[i % len(plain_in)])
        else:
            obj.update(batches[i % len(batches)])

    times: dict[str, list[float]] = {name: [] for name in [*variants, "sample_prio"]}
    for name in variants:  # warm-up
        for i in range(10):
            step(name, i)
    for r in range(args.rounds):
        for name in [*variants, "sample_prio"]:
            for i in range(args.updates):
                t0 = time.perf_counter()
                if name == "sample_prio":
                    batch = rb.sample()
                    batch["td_error"] = torch.rand(batch.shape)
                    update_priorities(rb, batch)
                else:
                    step(name, r * args.updates + i)
                times[name].append(time.perf_counter() - t0)

    med = {k: 1e3 * statistics.median(v) for k, v in times.items()}
    mean = {k: 1e3 * statistics.fmean(v) for k, v in times.items()}
    print(
        f"hidden {args.hidden}x{args.hidden}, batch {args.batch}, threads {args.threads}, obs {obs_dim}, "
        f"act {act_dim}, PER weights, {args.rounds} rounds x {args.updates} updates, torch {torch.__version__}"
    )
    print("| variant | median ms | mean ms | vs c_plain (median) |")
    print("|---|---|---|---|")
    for k in times:
        print(f"| {k} | {med[k]:.2f} | {mean[k]:.2f} | {med[k] / med['c_plain']:.2f}x |")
    print(f"a_sacloss / b_learner (median): {med['a_sacloss'] / med['b_learner']:.2f}x")
    print(f"b_learner / c_plain (median): {med['b_learner'] / med['c_plain']:.2f}x (target <= 1.5x)")
    forms = twin_q_forms(obs_dim, act_dim, args.hidden, args.batch)
    print(f"twin-critic forward+backward: stacked baddbmm {forms['bmm']:.3f} ms, vmap {forms['vmap']:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
