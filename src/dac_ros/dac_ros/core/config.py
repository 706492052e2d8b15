"""Configuration dataclasses. Defaults are the paper's settings (Kostrikov et al. 2019,
section 5 and appendix A); each field's ``help`` metadata says what it is and where the
value comes from, and doubles as the trainer's ``--help`` text.

Variants of the paper (reward form, absorbing states on/off, fixed or AIRL
discriminator, TD3 on the environment reward, behavioural cloning) are chosen by
:func:`variant`.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from typing import Any, Literal

from dac_ros.core.absorbing import IDLE_ACTION
from dac_ros.core.device import device_name
from dac_ros.settings import all_positive, documented, non_negative, one_of, positive, tuple_fields, unit_interval

RewardKind = Literal["dac", "gail", "logd", "env"]
DiscriminatorKind = Literal["mlp", "airl", "fixed"]
DiscriminatorInputs = Literal["state-action", "states"]
Schedule = Literal["episode", "step"]


@dataclass
class TD3Config:
    """TD3 (Fujimoto et al. 2018) as DAC uses it."""

    actor_hidden: tuple[int, ...] = documented((400, 300), "actor MLP hidden sizes, ReLU, tanh output (paper: 400-300)", check=all_positive)
    critic_hidden: tuple[int, ...] = documented((400, 300), "each twin critic's MLP hidden sizes, ReLU (paper: 400-300)", check=all_positive)
    actor_lr: float = documented(1e-3, "actor Adam learning rate (paper: 1e-3)", check=positive)
    critic_lr: float = documented(1e-3, "critic Adam learning rate (paper: 1e-3)", check=positive)
    actor_lr_decay: float = documented(0.5, "factor applied to the actor learning rate every actor_lr_decay_every steps "
                                     "(paper: 0.5)", check=positive)
    actor_lr_decay_every: int = documented(100_000, "TD3 training steps between actor learning-rate decays (paper: 1e5)", check=positive)
    actor_grad_clip: float = documented(40.0, "global gradient-norm clip of the actor (paper: 40); <= 0 disables")
    gamma: float = documented(0.99, "discount factor (paper: 0.99)", check=unit_interval)
    tau: float = documented(0.005, "Polyak rate of the target networks (TD3: 0.005)", check=unit_interval)
    policy_noise: float = documented(0.2, "std of the target-policy smoothing noise (TD3: 0.2)", check=non_negative)
    noise_clip: float = documented(0.5, "clip of the target-policy smoothing noise (TD3: 0.5)", check=non_negative)
    policy_delay: int = documented(2, "critic updates per actor and target update (TD3: 2)", check=positive)
    exploration_noise: float = documented(0.1, "std of the Gaussian exploration noise, in [-1, 1] action units (TD3: 0.1)", check=non_negative)
    batch_size: int = documented(100, "TD3 minibatch size (paper: 100)", check=positive)
    actor_warmup_updates: int = documented(1000, "critic updates before the first actor update; actions stay uniformly "
                                         "random until then (the authors' code: 1000; the paper does not say). "
                                         "Without it the first actor steps, taken on a barely trained critic, "
                                         "can saturate the tanh output for good", check=non_negative)
    bc_weight: float = documented(0.0, "with demonstrations: weight w of a behavioural-cloning term in the actor "
                                       "loss, -Q / mean|Q| + w |pi(s_e) - a_e|^2 on an expert minibatch (TD3+BC, "
                                       "Fujimoto and Gu 2021: w = 0.4); 0: TD3's actor loss. With a cloned start on "
                                       "teleoperated Kuka-Reach demonstrations it did not reach 90 % sooner "
                                       "(benchmark report, decay)", check=non_negative)
    critic_layer_norm: bool = documented(False, "layer normalisation (no learned scale) before every hidden ReLU of the "
                                       "critics; bounds how far Q extrapolates into rarely visited states "
                                       "(Ball et al. 2023); the paper has none")
    orthogonal_init: bool = documented(True, "orthogonal weights, zero biases, actor output gain 0.01 (the authors' code; "
                                     "the paper does not say); off: torch.nn.Linear's default")


@dataclass
class DiscriminatorConfig:
    """The off-policy discriminator (section 4.3) trained with a gradient penalty."""

    kind: DiscriminatorKind = documented("mlp", "mlp: D(s, a), an MLP as in GAIL (the paper's); airl: g(s) + gamma h(s') "
                                         "- h(s) (Fu et al.); fixed: untrained, outputs 0.5 everywhere (ablation)",
                                         check=one_of("mlp", "airl", "fixed"))
    inputs: DiscriminatorInputs = documented("state-action", "what the mlp discriminator judges: state-action = D(s, a) "
                                             "(the paper's); states = D(s, s'), where a step went rather than "
                                             "what was commanded (state-only, as GAIfO, Torabi et al. 2018): a "
                                             "command that a limit stops scores as standing still; on teleoperated "
                                             "Kuka-Reach demonstrations no faster to 90 % (benchmark report, decay)",
                                             check=one_of("state-action", "states"))
    hidden: tuple[int, ...] = documented((100, 100), "discriminator MLP hidden sizes, tanh (paper: 2x100 as in GAIL; the "
                                             "authors' code used 256-256)", check=all_positive)
    lr: float = documented(1e-3, "discriminator Adam learning rate (paper: 1e-3)", check=positive)
    gradient_penalty: float = documented(10.0, "weight lambda of the gradient penalty (paper: 10); 0 disables", check=non_negative)
    batch_size: int = documented(100, "policy and expert minibatch size of each discriminator step (paper: 100)", check=positive)


@dataclass
class AgentConfig:
    """Everything a DAC agent needs besides the dimensions and the expert data."""

    reward: RewardKind = documented("dac", "reward from the discriminator logit: dac = log D - log(1 - D), "
                                   "gail = -log(1 - D), logd = log D; env = the environment's reward (plain TD3)")
    absorbing: bool = documented(True, "learn absorbing-state rewards (DAC); off = the classic done mask")
    subsampling: int = documented(20, "keep every N-th expert transition, random offset per trajectory, absorbing "
                              "ones always (paper MuJoCo: 20; Kuka tasks: 1)", check=positive)
    keep_idle_expert_steps: bool = documented(False, "keep demonstration steps whose action is zero (teleoperation "
                                             "pauses); by default they are dropped from the expert buffer, "
                                             "which otherwise rewards standing still")
    idle_action: float = documented(IDLE_ACTION, "a demonstration step is idle when no component of its action (in "
                                   "[-1, 1] units) exceeds this: a zero displacement by default; larger "
                                   "values also drop an operator's hesitations", check=non_negative)
    expert_absorbing_weight: float = documented(1.0, "weight of the demonstrations' absorbing transitions in the "
                                               "discriminator loss (paper: 1). The discriminator scores the "
                                               "absorbing state by how often each side ends its episodes, so a "
                                               "policy that finishes faster than slow demonstrations is "
                                               "taught to linger; with w, finishing up to w times as often "
                                               "per step as the demonstrations still earns a positive "
                                               "reward (teleoperated demonstrations: 4, see the benchmark "
                                               "report)", check=positive)
    normalize_observations: bool = documented(False, "standardise observations with the expert's mean and std (Orsini "
                                             "et al. 2021); off in the paper")
    start_steps: int = documented(1000, "uniformly random exploration steps before training starts (paper: 1000)", check=non_negative)
    catch_up: bool = documented(False, "when the start_steps random steps are done, book an update for each of "
                                       "them at once, so the updates keep pace with the env steps from the first "
                                       "one; off (the paper): only the steps after start_steps earn updates, and "
                                       "with td3.actor_warmup_updates the actor's first update waits a further "
                                       "that many env steps. From teleoperated Kuka-Reach demonstrations it "
                                       "reached 90 % a median 536 env steps sooner, every seed of 20 by 4000 "
                                       "(benchmark report, catch_up); on in the teleop preset")
    bc_pretrain_steps: int = documented(0, "behavioural-cloning steps of the actor on the demonstrations before the "
                                           "first env step (minibatches of td3.batch_size, Adam at td3.actor_lr); the "
                                           "actor then explores with its own actions plus noise from the start, not "
                                           "uniformly at random (start_steps and actor_warmup_updates still delay "
                                           "the updates); 0: the paper's random start. From teleoperated Kuka-Reach "
                                           "demonstrations it did not reach 90 % sooner (benchmark report, decay)",
                                           check=non_negative)
    schedule: Schedule = documented("episode", "episode: after each episode, as many discriminator then TD3 steps as "
                                       "it had steps (paper); step: updates_per_step of each per env step")
    updates_per_step: float = documented(1.0, "with schedule=step: discriminator and TD3 steps per environment step", check=positive)
    replay_capacity: int = documented(1_000_000, "policy replay buffer size in transitions", check=positive)
    device: str = documented("cpu", "torch device of the networks and their updates: cpu, cuda, cuda:N, or auto "
                                    "(CUDA where this machine has it); draws come from the CPU generator either "
                                    "way, so a seed gives the same draws on every device. Not a learning setting: "
                                    "a resumed run takes the device given now", check=device_name)
    td3: TD3Config = field(default_factory=TD3Config, metadata={"help": "TD3 settings"})
    discriminator: DiscriminatorConfig = field(default_factory=DiscriminatorConfig,
                                               metadata={"help": "discriminator settings"})

    @property
    def imitation(self) -> bool:
        """Rewards come from a discriminator (anything but ``reward == "env"``)."""
        return self.reward != "env"

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "AgentConfig":
        """The inverse of :meth:`to_dict` (lists read back as tuples); also reads older files."""
        d = dict(d)
        td3 = TD3Config(**tuple_fields(d.pop("td3", {})))
        disc = tuple_fields(d.pop("discriminator", {}))
        if disc.get("kind") in RENAMED_DISCRIMINATOR_KINDS:
            disc["kind"] = RENAMED_DISCRIMINATOR_KINDS[disc["kind"]]
        return cls(td3=td3, discriminator=DiscriminatorConfig(**disc), **d)


#: Discriminator kinds under their former names, as older checkpoints and config.json files spell
#: them: the MLP discriminator was called "gail", which also names a reward and a variant.
RENAMED_DISCRIMINATOR_KINDS = {"gail": "mlp"}


@dataclass
class BCConfig:
    """Behavioural cloning baseline: the TD3 actor regressed onto expert actions."""

    hidden: tuple[int, ...] = documented((400, 300), "actor MLP hidden sizes (same as the TD3 actor)", check=all_positive)
    lr: float = documented(1e-3, "Adam learning rate", check=positive)
    batch_size: int = documented(100, "minibatch size", check=positive)
    normalize_observations: bool = documented(False, "standardise observations with the expert statistics")


# The paper's comparisons, by name: reward form, absorbing states, discriminator kind.
VARIANTS: dict[str, dict[str, Any]] = {
    "dac": dict(reward="dac", absorbing=True, disc="mlp"),
    "dac-noabs": dict(reward="dac", absorbing=False, disc="mlp"),
    "gail": dict(reward="gail", absorbing=False, disc="mlp"),
    "gail-abs": dict(reward="gail", absorbing=True, disc="mlp"),
    "logd": dict(reward="logd", absorbing=False, disc="mlp"),
    "logd-abs": dict(reward="logd", absorbing=True, disc="mlp"),
    "airl": dict(reward="dac", absorbing=True, disc="airl"),
    "airl-noabs": dict(reward="dac", absorbing=False, disc="airl"),
    "fixed-gail": dict(reward="gail", absorbing=False, disc="fixed"),
    "fixed-logd": dict(reward="logd", absorbing=False, disc="fixed"),
    "td3": dict(reward="env", absorbing=False, disc="mlp"),
}
#: The settings a variant fixes (dotted names of AgentConfig fields): not settable on their own.
VARIANT_FIELDS = ("reward", "absorbing", "discriminator.kind")
VARIANT_HELP: dict[str, str] = {
    "dac": "DAC: log D - log(1 - D) with learned absorbing states",
    "dac-noabs": "the DAC reward without absorbing states",
    "gail": "-log(1 - D) without absorbing states (GAIL's reward; survival bias)",
    "gail-abs": "-log(1 - D) with absorbing states",
    "logd": "log D without absorbing states (step-penalty bias)",
    "logd-abs": "log D with absorbing states",
    "airl": "AIRL-structured discriminator g(s) + gamma h(s') - h(s) in TD3, absorbing states",
    "airl-noabs": "the AIRL discriminator without absorbing states",
    "fixed-gail": "untrained discriminator (D = 0.5) with -log(1 - D): the survival-bonus ablation",
    "fixed-logd": "untrained discriminator (D = 0.5) with log D",
    "td3": "TD3 on the environment's reward (no imitation): the learner's validation",
    "bc": "behavioural cloning on the demonstrations (baseline, no environment interaction)",
}


def variant(name: str, base: AgentConfig | None = None) -> AgentConfig:
    """The :class:`AgentConfig` of a named variant, other settings taken from ``base``."""
    if name not in VARIANTS:
        raise KeyError(f"unknown variant {name!r}; choose from {sorted(VARIANTS)} (or 'bc')")
    spec = VARIANTS[name]
    base = AgentConfig() if base is None else base
    disc = dataclasses.replace(base.discriminator, kind=spec["disc"])
    return dataclasses.replace(base, reward=spec["reward"], absorbing=spec["absorbing"], discriminator=disc)


#: Named sets of agent settings for a kind of demonstrations, by their dotted AgentConfig field names (the
#: dac_learner parameters without ``agent.``). A preset only changes the defaults: flags and parameters given
#: with it still apply on top. ``teleop``: measured on Kuka-Reach from 20 synthetic-teleop demonstrations over
#: 10 seeds (benchmark report, late decay, its variant named for the preset; with the paper's settings the
#: success decays there).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "teleop": {"expert_absorbing_weight": 4.0, "idle_action": 0.05, "discriminator.gradient_penalty": 1.0,
               "td3.exploration_noise": 0.2, "catch_up": True},
}
PRESET_HELP: dict[str, str] = {
    "paper": "the paper's settings",
    "teleop": "for demonstrations by people (teleoperation, synthetic_teleop): the demonstrations' absorbing "
              "transitions weighted 4, steps with no action component above 0.05 dropped as idle, gradient "
              "penalty 1 (paper: 10), exploration noise 0.2 (TD3: 0.1), the random start's updates caught up "
              "(catch_up); keeps DAC from learning to linger near the goal as slow demonstrations do "
              "(benchmark report, late decay) and reaches 90 % sooner (benchmark report, catch_up)",
}


def preset_values(name: str) -> str:
    """What preset ``name`` sets, as its ``agent.*`` parameters: ``agent.catch_up=true, ...``."""
    return ", ".join(f"agent.{k}={json.dumps(v)}" for k, v in PRESETS[name].items())


def with_settings(config: Any, values: dict[str, Any]) -> Any:
    """A copy of dataclass instance ``config`` with the ``values`` of dotted field names set
    (``td3.exploration_noise``: a field of a nested dataclass)."""
    flat: dict[str, Any] = {}
    nested: dict[str, dict[str, Any]] = {}
    for name, value in values.items():
        head, _, rest = name.partition(".")
        if rest:
            nested.setdefault(head, {})[rest] = value
        else:
            flat[head] = value
    return dataclasses.replace(config, **flat,
                               **{head: with_settings(getattr(config, head), inner) for head, inner in nested.items()})


def preset(name: str, base: AgentConfig | None = None) -> AgentConfig:
    """``base`` (default: the paper's settings) with preset ``name``'s settings."""
    if name not in PRESETS:
        raise KeyError(f"unknown preset {name!r}; choose from {sorted(PRESETS)}")
    return with_settings(AgentConfig() if base is None else base, PRESETS[name])
