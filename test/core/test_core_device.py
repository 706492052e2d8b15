"""The ``device`` setting: names are checked, a device this machine lacks is refused in one line, and an
agent trains on every device this machine has, from the same draws, into checkpoints that load anywhere."""
import dataclasses

import numpy as np
import pytest
import torch

from dac_ros.core.agent import DACAgent
from dac_ros.core.config import AgentConfig, DiscriminatorConfig, TD3Config, variant
from dac_ros.core.device import resolve_device
from dac_ros.core.toy import PointReach, point_reach_demonstrations
from dac_ros.settings import problems

SMALL = AgentConfig(subsampling=1, start_steps=20, td3=TD3Config(actor_hidden=(32, 32), critic_hidden=(32, 32),
                                                                 actor_warmup_updates=0),
                    discriminator=DiscriminatorConfig(hidden=(32, 32)))
#: Every device this machine has: the CPU, and CUDA where there is one.
DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.fixture(scope="module")
def demos():
    return point_reach_demonstrations(5, seed=0)


def trained(demos, device: str, algo: str = "dac") -> DACAgent:
    agent = DACAgent(4, 2, dataclasses.replace(variant(algo, SMALL), device=device), demos, seed=3)
    env = PointReach()
    obs, _ = env.reset(seed=1)
    for _ in range(80):
        action = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(action)
        agent.observe(obs, action, nxt, term, trunc, r)
        obs = env.reset()[0] if term or trunc else nxt
    agent.update()          # every booked update: discriminator steps, then TD3 steps
    return agent


def test_device_names_are_checked_and_auto_takes_what_the_machine_has():
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    for bad in ("gpu", "cuda:x", "", "CPU"):
        with pytest.raises(ValueError, match="must be cpu, cuda, cuda:N or auto"):
            resolve_device(bad)
    assert [p for p in problems(AgentConfig(device="tpu")) if p.startswith("device")]
    assert not problems(AgentConfig(device="cuda:1"))      # a well-formed name: the machine decides


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_on_a_machine_without_it_is_refused_in_one_line_that_says_what_to_use(demos):
    with pytest.raises(ValueError, match=r"no CUDA device .*use cpu, or auto") as error:
        DACAgent(4, 2, dataclasses.replace(SMALL, device="cuda"), demos, seed=0)
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("algo", ["dac", "airl", "fixed-gail"])
def test_the_agent_trains_on_the_device_and_its_checkpoint_loads_on_the_cpu(demos, device, algo):
    agent = trained(demos, device, algo)
    networks = [agent.td3.actor, agent.td3.critic, agent.td3.actor_target, agent.reward_model.network]
    assert all(p.device.type == device for net in networks for p in net.parameters())
    assert agent.td3_steps > 0 and np.isfinite(agent.update(2)["critic_loss"])

    state = agent.state_dict(include_replay=True)
    tensors = [v for v in _leaves(state) if isinstance(v, torch.Tensor)]
    assert tensors and all(t.device.type == "cpu" for t in tensors)   # a checkpoint loads anywhere
    on_cpu = DACAgent.from_state_dict(state, device="cpu")
    obs = np.random.default_rng(5).uniform(-1, 1, (8, 4)).astype(np.float32)
    for o in obs:
        np.testing.assert_allclose(on_cpu.act(o, explore=False), agent.act(o, explore=False), atol=1e-6)


@pytest.mark.skipif(len(DEVICES) < 2, reason="this machine has only the CPU")
def test_the_same_seed_learns_the_same_policy_on_cuda_as_on_the_cpu(demos):
    cpu, cuda = trained(demos, "cpu"), trained(demos, "cuda")
    obs = np.random.default_rng(6).uniform(-1, 1, (16, 4)).astype(np.float32)
    for o in obs:  # the same draws; only floating-point rounding differs
        np.testing.assert_allclose(cuda.act(o, explore=False), cpu.act(o, explore=False), atol=1e-3)


def test_a_resumed_agent_runs_where_it_is_told_not_where_it_was_saved(demos):
    state = trained(demos, "cpu").state_dict()
    state["config"]["device"] = "cuda:7"                            # saved on a machine with 8 GPUs
    assert DACAgent.from_state_dict(state, device="cpu").device == torch.device("cpu")


def _leaves(tree):
    if isinstance(tree, dict):
        for v in tree.values():
            yield from _leaves(v)
    elif isinstance(tree, (list, tuple)):
        for v in tree:
            yield from _leaves(v)
    else:
        yield tree



def test_threads_0_means_one_per_core_for_the_trainer_as_for_the_node(tmp_path):
    import os

    from dac_ros.core.device import cpu_threads
    from dac_ros.train_cli import main

    assert cpu_threads(0) == (os.cpu_count() or 1) and cpu_threads(3) == 3
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert main(["--task", "point-reach", "--demos", "2", "--steps", "10", "--eval-every", "10",
                     "--dense-eval-every", "0", "--eval-episodes", "1", "--threads", "0", "--no-progress",
                     "--run-dir", str(tmp_path / "run")]) == 0
        assert torch.get_num_threads() == (os.cpu_count() or 1)
    finally:
        torch.set_num_threads(before)
