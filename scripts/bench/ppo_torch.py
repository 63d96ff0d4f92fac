#!/usr/bin/env python3
"""PyTorch CPU reference for the PPO update benchmark (learn/benches/ppo_update.rs).

Runs rsl_rl 5.0.1's PPO mini-batch step with the same shapes as the Rust benchmark:
actor MLP (obs -> hidden... -> actions, ELU) with a "scalar" std parameter, critic MLP
(-> 1), Gaussian log-prob and entropy, KL for the adaptive schedule (inference mode, from the
same forward pass), clipped surrogate, clipped value loss, entropy bonus, backward,
clip_grad_norm_(1.0) over all parameters and one Adam step. Mini-batches are drawn from a
random permutation of a synthetic rollout, as rsl_rl's mini_batch_generator does.

Prints one JSON line: {"wall_secs_per_step": ..., "cpu_secs_per_step": ..., ...}.
Not a test dependency: `pip install torch` (CPU) to run it.
"""
import argparse
import json
import time

import torch
from torch import nn


def mlp(inp, hidden, out):
    layers, d = [], inp
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ELU()]
        d = h
    layers.append(nn.Linear(d, out))
    return nn.Sequential(*layers)


def parity(d):
    """One rsl_rl mini-batch step on the weights and data that learn/examples/torch_parity.rs
    wrote to directory `d`; writes the loss terms, the gradient before clipping and the
    parameters after clip + Adam back, in the Rust layout (W as [in x out] row-major, then b)."""
    import numpy as np
    meta = json.load(open(f"{d}/meta.json"))
    rd = lambda name: torch.from_numpy(np.fromfile(f"{d}/{name}.f32", dtype="<f4").copy())
    B, da, dc, A = meta["batch"], meta["actor_obs"], meta["critic_obs"], meta["actions"]
    actor = mlp(da, meta["actor_hidden"], A)
    critic = mlp(dc, meta["critic_hidden"], 1)

    def load(net, flat):
        off = 0
        for layer in net:
            if isinstance(layer, nn.Linear):
                i, o = layer.in_features, layer.out_features
                layer.weight.data = flat[off:off + i * o].reshape(i, o).t().contiguous()
                off += i * o
                layer.bias.data = flat[off:off + o].clone()
                off += o

    def flat(net, grad):
        out = []
        for layer in net:
            if isinstance(layer, nn.Linear):
                w = layer.weight.grad if grad else layer.weight.data
                b = layer.bias.grad if grad else layer.bias.data
                out += [w.t().reshape(-1), b.reshape(-1)]
        return torch.cat(out)

    load(actor, rd("actor_params"))
    load(critic, rd("critic_params"))
    std = nn.Parameter(rd("std"))
    params = list(actor.parameters()) + list(critic.parameters()) + [std]
    opt = torch.optim.Adam(params, lr=meta["lr"])
    ob, cb, ab = rd("ao").reshape(B, da), rd("co").reshape(B, dc), rd("act").reshape(B, A)
    old_lp, old_mu, old_sigma = rd("old_lp"), rd("old_mu").reshape(B, A), rd("old_sigma").reshape(B, A)
    v_old, ret, adv = rd("v_old"), rd("ret"), rd("adv")
    clip = meta["clip"]
    mu = actor(ob)
    sigma = std.expand_as(mu)
    dist = torch.distributions.Normal(mu, sigma)
    logp = dist.log_prob(ab).sum(-1)
    entropy = dist.entropy().sum(-1)
    value = critic(cb).squeeze(-1)
    with torch.inference_mode():
        kl = torch.sum(torch.log(sigma / old_sigma + 1e-5)
                       + (old_sigma.pow(2) + (old_mu - mu).pow(2)) / (2.0 * sigma.pow(2)) - 0.5, dim=-1).mean()
    ratio = torch.exp(logp - old_lp)
    surrogate = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)).mean()
    v_clipped = v_old + (value - v_old).clamp(-clip, clip)
    value_loss = torch.max((value - ret).pow(2), (v_clipped - ret).pow(2)).mean()
    loss = surrogate + meta["value_loss_coef"] * value_loss - meta["entropy_coef"] * entropy.mean()
    opt.zero_grad()
    loss.backward()
    torch.cat([flat(actor, True), flat(critic, True), std.grad.reshape(-1)]).detach().numpy().astype("<f4").tofile(f"{d}/torch_grads.f32")
    norm = nn.utils.clip_grad_norm_(params, meta["max_grad_norm"])
    opt.step()
    torch.cat([flat(actor, False), flat(critic, False), std.data.reshape(-1)]).detach().numpy().astype("<f4").tofile(f"{d}/torch_params_after.f32")
    json.dump({"surrogate": surrogate.item(), "value": value_loss.item(), "entropy": entropy.mean().item(),
               "total": loss.item(), "kl": kl.item(), "grad_norm": float(norm)}, open(f"{d}/torch_loss.json", "w"))
    print(json.dumps({"parity": d, "torch_version": torch.__version__}))


def parity_update(d):
    """A full rsl_rl PPO.update (epochs x mini-batches over the permutation the Rust side drew,
    adaptive learning rate, clip, Adam) on the rollout in directory `d`; writes the parameters
    after it, the learning rate after each step and the mean losses."""
    import numpy as np
    meta = json.load(open(f"{d}/meta.json"))
    rd = lambda name: torch.from_numpy(np.fromfile(f"{d}/{name}.f32", dtype="<f4").copy())
    N, da, dc, A = meta["batch"], meta["actor_obs"], meta["critic_obs"], meta["actions"]
    actor = mlp(da, meta["actor_hidden"], A)
    critic = mlp(dc, meta["critic_hidden"], 1)

    def load(net, flat):
        off = 0
        for layer in net:
            if isinstance(layer, nn.Linear):
                i, o = layer.in_features, layer.out_features
                layer.weight.data = flat[off:off + i * o].reshape(i, o).t().contiguous()
                off += i * o
                layer.bias.data = flat[off:off + o].clone()
                off += o

    def flat(net):
        out = []
        for layer in net:
            if isinstance(layer, nn.Linear):
                out += [layer.weight.data.t().reshape(-1), layer.bias.data.reshape(-1)]
        return torch.cat(out)

    load(actor, rd("actor_params"))
    load(critic, rd("critic_params"))
    std = nn.Parameter(rd("std"))
    params = list(actor.parameters()) + list(critic.parameters()) + [std]
    lr = meta["lr"]
    opt = torch.optim.Adam(params, lr=lr)
    obs, cobs, acts = rd("ao").reshape(N, da), rd("co").reshape(N, dc), rd("act").reshape(N, A)
    old_lp_all, old_mu_all, old_sigma_all = rd("old_lp"), rd("old_mu").reshape(N, A), rd("old_sigma").reshape(N, A)
    v_old_all, ret_all, adv_all = rd("v_old"), rd("ret"), rd("adv")
    perm = torch.from_numpy(np.fromfile(f"{d}/perm.u64", dtype="<u8").astype("int64"))
    clip, nmb, epochs = meta["clip"], meta["num_mini_batches"], meta["epochs"]
    mbs = N // nmb
    lrs, sums = [], {"value": 0.0, "surrogate": 0.0, "entropy": 0.0, "kl": 0.0}
    for _ in range(epochs):
        for i in range(nmb):
            idx = perm[i * mbs:(i + 1) * mbs]
            mu = actor(obs[idx])
            sigma = std.expand_as(mu)
            dist = torch.distributions.Normal(mu, sigma)
            logp = dist.log_prob(acts[idx]).sum(-1)
            entropy = dist.entropy().sum(-1)
            value = critic(cobs[idx]).squeeze(-1)
            old_sigma, old_mu = old_sigma_all[idx], old_mu_all[idx]
            with torch.inference_mode():
                kl = torch.sum(torch.log(sigma / old_sigma + 1e-5)
                               + (old_sigma.pow(2) + (old_mu - mu).pow(2)) / (2.0 * sigma.pow(2)) - 0.5, dim=-1).mean()
                if kl > meta["desired_kl"] * 2.0:
                    lr = max(meta["min_lr"], lr / 1.5)
                elif 0.0 < kl < meta["desired_kl"] / 2.0:
                    lr = min(meta["max_lr"], lr * 1.5)
                for g in opt.param_groups:
                    g["lr"] = lr
            lrs.append(lr)
            adv, v_old, ret = adv_all[idx], v_old_all[idx], ret_all[idx]
            ratio = torch.exp(logp - old_lp_all[idx])
            surrogate = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)).mean()
            v_clipped = v_old + (value - v_old).clamp(-clip, clip)
            value_loss = torch.max((value - ret).pow(2), (v_clipped - ret).pow(2)).mean()
            loss = surrogate + meta["value_loss_coef"] * value_loss - meta["entropy_coef"] * entropy.mean()
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(params, meta["max_grad_norm"])
            opt.step()
            sums["value"] += value_loss.item()
            sums["surrogate"] += surrogate.item()
            sums["entropy"] += entropy.mean().item()
            sums["kl"] += kl.item()
    n = epochs * nmb
    torch.cat([flat(actor), flat(critic), std.data.reshape(-1)]).numpy().astype("<f4").tofile(f"{d}/torch_params_after.f32")
    json.dump({**{k: v / n for k, v in sums.items()}, "lrs": lrs}, open(f"{d}/torch_update.json", "w"))
    print(json.dumps({"parity_update": d}))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--parity-update", type=str, default=None,
                   help="directory written by learn/examples/torch_parity.rs: run a full update")
    p.add_argument("--parity", type=str, default=None,
                   help="directory written by learn/examples/torch_parity.rs: run one step and write results")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=4)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--minibatch", type=int, default=24576)
    p.add_argument("--num-mini-batches", type=int, default=4)
    p.add_argument("--actor-obs", type=int, default=95)
    p.add_argument("--critic-obs", type=int, default=116)
    p.add_argument("--actions", type=int, default=28)
    p.add_argument("--hidden", type=str, default="512,256,128")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    if a.parity:
        parity(a.parity)
        return
    if a.parity_update:
        parity_update(a.parity_update)
        return
    torch.manual_seed(0)
    hidden = [int(h) for h in a.hidden.split(",")]
    actor = mlp(a.actor_obs, hidden, a.actions)
    critic = mlp(a.critic_obs, hidden, 1)
    std = nn.Parameter(torch.ones(a.actions))
    params = list(actor.parameters()) + list(critic.parameters()) + [std]
    opt = torch.optim.Adam(params, lr=1e-3)
    lr, desired_kl, clip, vcoef, ecoef = 1e-3, 0.01, 0.2, 1.0, 0.01

    n = a.minibatch * a.num_mini_batches
    obs = torch.randn(n, a.actor_obs)
    cobs = torch.randn(n, a.critic_obs)
    with torch.no_grad():
        old_mu = actor(obs)
        old_v = critic(cobs).squeeze(-1)
    old_sigma = torch.ones(n, a.actions)
    actions = old_mu + torch.randn_like(old_mu)
    old_logp = torch.distributions.Normal(old_mu, old_sigma).log_prob(actions).sum(-1)
    returns = old_v + torch.randn(n)
    adv = torch.randn(n)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    perm = torch.randperm(n)

    def step(i):
        nonlocal lr
        idx = perm[(i % a.num_mini_batches) * a.minibatch:(i % a.num_mini_batches + 1) * a.minibatch]
        ob, cb, ab = obs[idx], cobs[idx], actions[idx]
        mu = actor(ob)
        sigma = std.expand_as(mu)
        dist = torch.distributions.Normal(mu, sigma)
        logp = dist.log_prob(ab).sum(-1)
        entropy = dist.entropy().sum(-1)
        value = critic(cb).squeeze(-1)
        with torch.inference_mode():
            kl = torch.sum(torch.log(sigma / old_sigma[idx] + 1e-5)
                           + (old_sigma[idx].pow(2) + (old_mu[idx] - mu).pow(2)) / (2.0 * sigma.pow(2)) - 0.5, dim=-1)
            kl_mean = kl.mean()
            if kl_mean > desired_kl * 2.0:
                lr = max(1e-5, lr / 1.5)
            elif 0.0 < kl_mean < desired_kl / 2.0:
                lr = min(1e-2, lr * 1.5)
            for g in opt.param_groups:
                g["lr"] = lr
        ratio = torch.exp(logp - old_logp[idx])
        surr = -adv[idx] * ratio
        surr_c = -adv[idx] * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)
        surrogate_loss = torch.max(surr, surr_c).mean()
        tv = old_v[idx]
        v_clipped = tv + (value - tv).clamp(-clip, clip)
        value_loss = torch.max((value - returns[idx]).pow(2), (v_clipped - returns[idx]).pow(2)).mean()
        loss = surrogate_loss + vcoef * value_loss - ecoef * entropy.mean()
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()

    for i in range(a.warmup):
        step(i)
    w0, c0 = time.perf_counter(), time.process_time()
    for i in range(a.steps):
        step(i)
    w1, c1 = time.perf_counter(), time.process_time()
    print(json.dumps({
        "torch_version": torch.__version__,
        "threads": a.threads,
        "steps": a.steps,
        "minibatch": a.minibatch,
        "wall_secs_per_step": (w1 - w0) / a.steps,
        "cpu_secs_per_step": (c1 - c0) / a.steps,
    }))


if __name__ == "__main__":
    main()
