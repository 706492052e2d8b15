"""Full DAC updates per second against Stable-Baselines3 TD3's ``train()``, side by side.

One "full DAC update" is one discriminator step (GAN loss + gradient penalty) plus one
TD3 step (twin critics, the delayed actor every second step, target updates), with the
reward of the TD3 batch recomputed by the discriminator. SB3's ``TD3.train()`` does the
TD3 step alone. Same 400-300 networks, batch 100, policy delay 2, one CPU thread,
Kuka-Reach dimensions (42-dim observation, 3-dim action); buffers pre-filled with random
transitions. The full update runs five times on the same networks and batches: as the
agent runs it, with autograd's discriminator step instead of the MLP discriminator's
hand-written (closed-form) one, with torch's ``Optimizer.step`` instead of LeanAdam's, and
with each TD3 batch's rewards scored in a discriminator pass of its own instead of up to
``SCORED_TOGETHER`` batches in one, and with the discriminator's tanh layers computed by
``torch.tanh`` instead of ``logistic_tanh``.
The contestants are timed in turns (the order rotating each round), ``--repeats`` times,
and medians reported, of wall-clock time and of the thread's CPU time (on a shared
machine the latter leaves out the time other processes hold the core); the closed-form
step's gain is the median over rounds of the two full updates' ratio in the same round.
Each contestant's floating-point operations per update are counted (torch's
``FlopCounterMode``: matrix products) and turned into a rate, next to the rate of one
plain matrix product of the critics' and of the discriminator's middle-layer shapes and
of a large one: the ceiling the updates run against.

    python benchmarks/bench_update_speed.py [--updates 200] [--repeats 7]
Needs requirements/bench.txt (stable-baselines3).
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_table, write_section  # noqa: E402

from dac_ros.core import AgentConfig, DACAgent, Episode, TD3Config, variant  # noqa: E402
from dac_ros.core.agent import SCORED_TOGETHER  # noqa: E402
from dac_ros.core.networks import LogisticTanh  # noqa: E402

OBS_DIM, ACT_DIM = 42, 3
DAC = "DAC full update (ours)"
AUTOGRAD = "DAC full update, autograd discriminator step"
TORCH_STEP = "DAC full update, torch's Optimizer.step"
ONE_BY_ONE = "DAC full update, each TD3 batch scored on its own"
TORCH_TANH = "DAC full update, torch.tanh"


def random_episode(rng: np.random.Generator, steps: int) -> Episode:
    obs = rng.normal(size=(steps + 1, OBS_DIM)).astype(np.float32)
    return Episode(obs[:-1], rng.uniform(-1, 1, (steps, ACT_DIM)), obs[1:], terminated=bool(rng.random() < 0.5),
                   truncated=False, rewards=rng.normal(size=steps))


def with_torch_optimizers(agent: DACAgent) -> DACAgent:
    """``agent`` with each LeanAdam replaced by torch's own Adam (same settings and state)."""
    owners = [(agent.td3, "actor_optimizer"), (agent.td3, "critic_optimizer")]
    if agent.reward_model is not None and agent.reward_model.optimizer is not None:
        owners.append((agent.reward_model, "optimizer"))
    for owner, attr in owners:
        lean = getattr(owner, attr)
        group = lean.param_groups[0]
        plain = torch.optim.Adam(group["params"], lr=group["lr"], fused=group["fused"], foreach=group["foreach"])
        plain.load_state_dict(lean.state_dict())
        setattr(owner, attr, plain)
    return agent


def with_torch_tanh(agent: DACAgent) -> DACAgent:
    """``agent`` with its discriminator's ``LogisticTanh`` layers replaced by ``nn.Tanh`` (the same function)."""
    net = agent.reward_model.network.mlp.net
    for i, layer in enumerate(net):
        if isinstance(layer, LogisticTanh):
            net[i] = torch.nn.Tanh()
    return agent


def our_agent(name: str, rng: np.random.Generator, fill: int, closed_form: bool = True,
              scored_together: int | None = None) -> DACAgent:
    """``fill`` random transitions; ``closed_form``: the MLP discriminator's hand-written step (else autograd's);
    ``scored_together``: TD3 batches scored in one discriminator pass (default: the agent's)."""
    demos = [random_episode(rng, 10) for _ in range(20)]
    # No actor warm-up: the actor updates every second step from the first, as SB3's does.
    config = AgentConfig(subsampling=1, td3=TD3Config(actor_warmup_updates=0))
    agent = DACAgent(OBS_DIM, ACT_DIM, variant(name, config),
                     demos if name != "td3" else None, seed=0)
    while len(agent.replay) < fill:
        agent.add_episode(random_episode(rng, 20))
    if agent.reward_model is not None:
        agent.reward_model.closed_form = closed_form
    if scored_together is not None:
        agent.scored_together = scored_together
    return agent


def sb3_model(rng: np.random.Generator, fill: int):
    import gymnasium as gym
    from stable_baselines3 import TD3
    from stable_baselines3.common.logger import configure

    class Shape(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

        def reset(self, seed=None, options=None):
            return np.zeros(OBS_DIM, np.float32), {}

        def step(self, action):
            return np.zeros(OBS_DIM, np.float32), 0.0, False, False, {}

    model = TD3("MlpPolicy", Shape(), learning_rate=1e-3, batch_size=100, policy_delay=2, tau=0.005, gamma=0.99,
                target_policy_noise=0.2, target_noise_clip=0.5, learning_starts=0,
                policy_kwargs=dict(net_arch=[400, 300]), device="cpu", seed=0)
    model.set_logger(configure(None, [""]))
    for _ in range(fill):
        model.replay_buffer.add(rng.normal(size=(1, OBS_DIM)).astype(np.float32),
                                rng.normal(size=(1, OBS_DIM)).astype(np.float32),
                                rng.uniform(-1, 1, (1, ACT_DIM)).astype(np.float32), rng.normal(size=1),
                                (rng.random(1) < 0.05).astype(np.float32), [{}])
    model._current_progress_remaining = 1.0
    return model


def gemm_gflops(m: int, k: int, n: int, seconds: float = 0.5) -> float:
    """GFLOP/s of ``(m, k) @ (k, n)`` products run back to back for about ``seconds``."""
    a, b = torch.randn(m, k), torch.randn(k, n)
    for _ in range(3):
        a @ b
    calls, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        a @ b
        calls += 1
    return 2.0 * m * k * n * calls / elapsed / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--updates", type=int, default=200, help="updates per timed block")
    parser.add_argument("--repeats", type=int, default=7, help="timed blocks per contestant")
    parser.add_argument("--fill", type=int, default=10_000, help="transitions pre-filled in each buffer")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    import stable_baselines3

    contestants = {
        DAC: our_agent("dac", np.random.default_rng(1), args.fill),
        AUTOGRAD: our_agent("dac", np.random.default_rng(1), args.fill, closed_form=False),  # same data
        TORCH_STEP: with_torch_optimizers(our_agent("dac", np.random.default_rng(1), args.fill)),  # same data
        ONE_BY_ONE: our_agent("dac", np.random.default_rng(1), args.fill, scored_together=1),  # same data
        TORCH_TANH: with_torch_tanh(our_agent("dac", np.random.default_rng(1), args.fill)),  # same data
        "TD3 update alone (ours)": our_agent("td3", rng, args.fill),
        "SB3 TD3.train()": sb3_model(rng, args.fill),
    }

    def run(name: str, n: int) -> None:
        c = contestants[name]
        if isinstance(c, DACAgent):
            c.update(n)
        else:
            c.train(gradient_steps=n, batch_size=100)

    flops = {}
    for name in contestants:  # warm-up, counting floating-point operations (an even count: half with the actor)
        with FlopCounterMode(display=False) as counter:
            run(name, 20)
        flops[name] = counter.get_total_flops() / 20
    load_start = os.getloadavg()[0]
    names = list(contestants)
    rates: dict[str, list[float]] = {name: [] for name in names}      # per wall-clock second
    cpu_rates: dict[str, list[float]] = {name: [] for name in names}  # per second of this thread's CPU time
    for round_ in range(args.repeats):
        for name in names[round_ % len(names):] + names[:round_ % len(names)]:
            wall, cpu = time.perf_counter(), time.thread_time()
            run(name, args.updates)
            cpu_rates[name].append(args.updates / (time.thread_time() - cpu))
            rates[name].append(args.updates / (time.perf_counter() - wall))
    medians = {name: statistics.median(r) for name, r in rates.items()}
    cpu_medians = {name: statistics.median(r) for name, r in cpu_rates.items()}
    load_end = os.getloadavg()[0]
    sb3 = medians["SB3 TD3.train()"]

    def per_round(by: dict[str, list[float]], other: str) -> list[float]:
        """The full update's rate over ``other``'s, round by round (timed next to each other: same load)."""
        return [a / b for a, b in zip(by[DAC], by[other])]

    dac_over_sb3 = per_round(cpu_rates, "SB3 TD3.train()")
    paired, wins = statistics.median(dac_over_sb3), sum(r > 1.0 for r in dac_over_sb3)
    gflops = {name: flops[name] * m / 1e9 for name, m in medians.items()}
    rows = [[name, f"{m:.1f}", f"{min(rates[name]):.1f}-{max(rates[name]):.1f}", f"{cpu_medians[name]:.1f}",
             f"{m / sb3:.2f}x", f"{flops[name] / 1e6:.1f}", f"{gflops[name]:.0f}"] for name, m in medians.items()]
    gemm = {"100x400 @ 400x300": gemm_gflops(100, 400, 300), "300x100 @ 100x100": gemm_gflops(300, 100, 100),
            "1024x1024 @ 1024x1024": gemm_gflops(1024, 1024, 1024)}
    dac, td3 = DAC, "TD3 update alone (ours)"
    # The full update if its extra (discriminator) work ran at the TD3 step's rate:
    at_td3_rate = gflops[td3] * 1e9 / flops[dac]
    extra_flops, extra_seconds = flops[dac] - flops[td3], 1 / medians[dac] - 1 / medians[td3]
    disc_gemm = gemm["300x100 @ 100x100"]
    body = (f"Command: `python benchmarks/bench_update_speed.py --updates {args.updates} --repeats {args.repeats}`; "
            f"torch {torch.__version__}, stable-baselines3 {stable_baselines3.__version__}, "
            f"{torch.get_num_threads()} thread, Python {platform.python_version()}.\n\n"
            "Actor and critics 400-300 ReLU, discriminator 100-100 tanh, batch 100 (discriminator: 100 policy + "
            "100 expert + 100 interpolates), policy delay 2, no actor warm-up, observation 42, action 3. Blocks of "
            f"{args.updates} updates, timed in turns (the order rotating each round), {args.repeats} blocks each; "
            "updates per second of wall-clock time and of the thread's CPU time. MFLOP/update: counted by torch's "
            f"FlopCounterMode over 20 updates (matrix products only). Load average (1 min) at start / end: "
            f"{load_start:.1f} / {load_end:.1f}, on a shared machine of {os.cpu_count()} cores.\n\n"
            + markdown_table(["", "updates/s (median)", "range", "per CPU-second (median)", "vs SB3 train()",
                              "MFLOP/update", "GFLOP/s"], rows)
            + "\n\nOne matrix product alone, same thread: "
            + ", ".join(f"{k} {v:.0f} GFLOP/s" for k, v in gemm.items())
            + f".\n\nRatio full DAC update / SB3 TD3 train(): **{medians[dac] / sb3:.2f}x** (goal: at least 1.0x); "
              f"round by round (the two timed next to each other, so the host's changing speed cancels) "
              f"{paired:.2f}x (median of the rounds' ratios of CPU-time rates), the full update the faster in "
              f"{wins} of {args.repeats} rounds. "
              f"The discriminator adds {flops[dac] / flops[td3] - 1:.0%} to the TD3 step's operations; run at the TD3 "
              f"step's rate, the full update would make {at_td3_rate:.0f} updates/s, {at_td3_rate / sb3:.2f}x. It runs "
              f"at {extra_flops / extra_seconds / 1e9:.0f} GFLOP/s instead: at the {disc_gemm:.0f} GFLOP/s of a "
              f"300x100 @ 100x100 product alone its products would take {extra_flops / disc_gemm / 1e6:.2f} ms of its "
              f"{extra_seconds * 1e3:.2f} ms per update, and the rest goes to the work between them (element-wise "
              "operations, its optimiser step, sampling).")
    def gain_over(other: str, what: str) -> tuple[float, list[float], list[float], str]:
        """The full update against ``other``, round by round (same load): the median ratio of CPU-time
        rates, the ratios of CPU-time and of wall-clock rates, and a sentence saying so."""
        by_cpu, by_wall = per_round(cpu_rates, other), per_round(rates, other)
        gain = statistics.median(by_cpu)
        return gain, by_cpu, by_wall, (
            f"\n\n{what}: the full update is **{gain - 1:+.0%}** faster (median over rounds of the ratio of "
            f"CPU-time rates in the same round, {gain:.3f}x, range {min(by_cpu):.3f}-{max(by_cpu):.3f}x; of "
            f"wall-clock rates {statistics.median(by_wall):.3f}x).")

    gain, by_cpu, by_wall, text = gain_over(
        AUTOGRAD, "The discriminator step's gradients written out by hand (`MLPDiscriminator.loss_gradients_`) "
                  "against autograd's (double backpropagation through the penalty), same networks and batches")
    body += text
    lean_gain, lean_cpu, lean_wall, text = gain_over(
        TORCH_STEP, "The optimisers stepped through torch's functional Adam (`dac_ros.core.networks.LeanAdam`, "
                    "the same arithmetic on the same state) against `torch.optim.Adam.step` (its hooks, profiler "
                    "records and state collection on every call)")
    body += text
    scoring_gain, scoring_cpu, scoring_wall, text = gain_over(
        ONE_BY_ONE, f"The rewards of up to {SCORED_TOGETHER} TD3 batches scored in one discriminator pass (the "
                    "discriminator does not change during the TD3 steps of the paper's schedule; the same rewards "
                    "bit for bit) against a pass per batch")
    body += text
    tanh_gain, tanh_cpu, tanh_wall, text = gain_over(
        TORCH_TANH, "The discriminator's tanh layers computed as `2 * sigmoid(2x) - 1` "
                    "(`dac_ros.core.networks.logistic_tanh`: the same function to float32 rounding; torch's "
                    "CPU tanh kernel runs no faster with AVX2 or AVX-512 than without, its sigmoid does) against "
                    "`torch.tanh`")
    body += text
    headline = (f"full DAC update {medians[dac] / sb3:.2f}x SB3 TD3 train() (goal 1.0x; round by round {paired:.2f}x, "
                f"faster in {wins} of {args.repeats} rounds); our TD3 update alone "
                f"{medians[td3] / sb3:.2f}x; the closed-form discriminator step makes the full update {gain - 1:+.0%} "
                f"faster than autograd's, LeanAdam {lean_gain - 1:+.0%} faster than Optimizer.step, scoring the TD3 "
                f"batches together {scoring_gain - 1:+.0%} faster than one by one, logistic_tanh "
                f"{tanh_gain - 1:+.0%} faster than torch.tanh")
    write_section("update_speed", "Update speed: full DAC update vs SB3 TD3 train()", body,
                  {"updates": args.updates, "repeats": args.repeats, "rates": rates, "medians": medians,
                   "cpu_rates": cpu_rates, "cpu_medians": cpu_medians, "closed_form_gain_cpu": by_cpu,
                   "closed_form_gain_wall": by_wall, "lean_adam_gain_cpu": lean_cpu, "lean_adam_gain_wall": lean_wall,
                   "scored_together_gain_cpu": scoring_cpu, "scored_together_gain_wall": scoring_wall,
                   "logistic_tanh_gain_cpu": tanh_cpu, "logistic_tanh_gain_wall": tanh_wall,
                   "dac_over_sb3_cpu": dac_over_sb3,
                   "flops_per_update": flops, "gemm_gflops": gemm},
                  headline=headline)
    print(body)


if __name__ == "__main__":
    main()
