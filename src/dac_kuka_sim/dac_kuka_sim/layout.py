"""The observation layout of every task: the one place where it is written down.

An observation is a flat ``float32`` vector made of named fields, in this order:

=================  ====  ==============================================================
field              size  content
=================  ====  ==============================================================
``block_i_pos``    3     block ``i``'s centre minus the tool point, world axes, metres
                         (:data:`STATE_POSITION_SCALE`)
``block_i_rot``    6     block ``i``'s orientation: the first two columns of its
                         rotation matrix (its x and y axes in world coordinates)
``ee_pos``         3     the tool point minus the workspace box centre, world axes, metres
``ee_rot``         6     the tool's orientation, as for the blocks (held pointing down)
task encoding      3/6   Reach: ``target`` one-hot; PushNext: ``push`` one-hot then
                         ``next_to`` one-hot
goal offsets       3/9   Reach: ``target_pos``, the target block's centre minus the
                         tool point; PushNext: ``push_pos``, the block to push minus
                         the tool point, ``next_to_pos``, its partner minus the
                         block to push, then ``approach_pos``, the spot the push
                         starts from (:data:`PUSH_APPROACH_DISTANCE` behind the block
                         on the line from its partner, :data:`PUSH_HEIGHT` relative to
                         its centre) minus the tool point; all divided by
                         :data:`GOAL_POSITION_SCALE` (0.1 m): unit = 10 cm
``approach_fine``  3     PushNext only: ``approach_pos`` magnified, in 2 cm units
                         (:data:`FINE_POSITION_SCALE`), each entry clipped to [-1, 1]
=================  ====  ==============================================================

for blocks ``i = 0, 1, 2`` (red, green, blue). Why this form:

* Positions are given relative to the tool point, so where a block is from the
  gripper is directly readable instead of the difference of two absolute
  positions.
* The goal offsets repeat the chosen block's offset (and, for PushNext, where
  it must go) after the one-hots, at about unit scale (10 cm units). Without
  them a policy must learn to route one of three offsets by the one-hot before
  it can learn to move; measured here, TD3 on a dense reward got 7-10% success
  at 4-5k steps without that field and 80% with it. The per-block fields and
  the one-hot stay, so the state is still the paper's compact state (every
  block's pose, the tool's pose, the task) plus a readout of it.
* The state fields (every block's offset, the tool's position) are in metres,
  the goal offsets in 10 cm units: the quantity that decides the task is the
  large, well-conditioned signal and the context is small. With every position
  in 10 cm units (15 entries of magnitude 1-5 that all move with the tool) the
  networks' first layers saw inputs of norm about 10: the actor's tanh output
  saturated within its first few dozen Adam steps, TD3 on a dense reward
  peaked at 83% success in 4k steps (100% by 3k with metres) and DAC did not
  learn Kuka-Reach at all (90% within 3-4k steps with metres); see the
  benchmark report.
* PushNext's ``approach_pos`` is the same kind of readout for its first stage:
  where to push from is a nonlinear function of two offsets (the block's offset
  minus 9 cm along the unit vector to its partner), which the policy would
  otherwise have to learn before it can learn to push.
* ``approach_fine`` is the last few centimetres of that approach, magnified:
  the push only goes straight when it starts within 1-2 cm of the line, a
  tenth of a unit of ``approach_pos``, too small a signal for the learned
  policies to settle on: without this field DAC's policies stopped 3-8 cm off
  the spot. On the approach stage alone (``benchmarks/bench_pushnext_stages.py``,
  16k env steps, reach the spot within 1.5 cm) success went from 50-53 % to
  97-100 % for TD3 on a dense reward and from 3-7 % to 87-100 % for DAC.
  Clipped to [-1, 1], it stays small away from the spot.
* Orientations use the continuous 6-number form (two rotation-matrix columns):
  no quaternion sign flip, no angle wrap-around, entries in [-1, 1].
* The tool's own position (relative to the workspace box centre) tells the
  policy where the workspace limits are.

Frames: "world" is the frame of the Kuka's base, x pointing away from the robot
over the table, z up, origin on the table top (z = 0 is the table surface).
The tool point is the centre of the flange face of the Kuka's last link
(:data:`dac_kuka_sim.scene.TOOL_OFFSET` beyond link 7's frame).

:func:`observation_layout` returns the :class:`ObservationLayout` of a task; the
environment builds observations with :meth:`ObservationLayout.encode`, the
scripted experts read them back with :meth:`ObservationLayout.get`, and the
package README's table is :meth:`ObservationLayout.markdown_table` (a test
checks that they agree).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

#: Version of this layout, stored in every recorded bag (``observation_layout``): 4 = PushNext
#: gains ``approach_fine`` (54 entries; Reach unchanged); 3 = PushNext gains ``approach_pos``;
#: 2 = state positions in metres, goal offsets in 10 cm units; 1 (bags without the key) = every
#: position in 10 cm units.
#: Observations of different versions differ in size or in meaning.
LAYOUT_VERSION = 4
#: Metres per observation unit of the state's position entries (``block_i_pos``, ``ee_pos``).
STATE_POSITION_SCALE = 1.0
#: Metres per observation unit of the goal offsets (``target_pos``, ``push_pos``, ``next_to_pos``,
#: ``approach_pos``).
GOAL_POSITION_SCALE = 0.1
#: Metres per unit of PushNext's ``approach_fine`` (whose entries are clipped to [-1, 1]).
FINE_POSITION_SCALE = 0.02
#: Number of blocks in the scene.
NUM_BLOCKS = 3
#: The action: the tool's displacement along x, y and z, each in [-1, 1] (x max_step metres).
ACTION_DIM = 3
#: Block colours, in block index order (the one-hot index of a block).
BLOCK_COLOURS = ("red", "green", "blue")
#: PushNext: distance behind the block's centre, along the push, where the tool point starts pushing.
PUSH_APPROACH_DISTANCE = 0.09
#: PushNext: height of the tool point relative to the pushed block's centre while pushing (the tool
#: point is the bottom of the flange, so just below the centre).
PUSH_HEIGHT = -0.01
#: Bound on every position entry, metres (2 m); observations are clipped to it.
POSITION_BOUND_M = 2.0

REACH = "KukaReach-v0"
PUSH_NEXT = "KukaPushNext-v0"
TASKS = (REACH, PUSH_NEXT)


@dataclass(frozen=True)
class Field:
    """One named, contiguous part of an observation."""

    name: str
    size: int
    unit: str
    frame: str
    description: str
    low: float
    high: float
    start: int = 0
    #: metres per unit for a position field, ``None`` for the others
    scale: float | None = None

    @property
    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)


@dataclass(frozen=True)
class ObservationLayout:
    """The fields of one task's observation, in order."""

    task: str
    fields: tuple[Field, ...]
    _index: dict[str, Field] = field(init=False, repr=False, compare=False)
    _bounds: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_index", {f.name: f for f in self.fields})
        low = np.concatenate([np.full(f.size, f.low, np.float32) for f in self.fields])
        high = np.concatenate([np.full(f.size, f.high, np.float32) for f in self.fields])
        object.__setattr__(self, "_bounds", (low, high))

    @property
    def dim(self) -> int:
        """Length of the observation vector."""
        return sum(f.size for f in self.fields)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)

    def __getitem__(self, name: str) -> slice:
        """The slice of field ``name``, e.g. ``obs[layout["ee_pos"]]``."""
        return self._index[name].slice

    def field(self, name: str) -> Field:
        return self._index[name]

    def get(self, obs: np.ndarray, name: str) -> np.ndarray:
        """Field ``name`` of ``obs`` (shape ``(..., dim)``) -> ``(..., size)``."""
        return np.asarray(obs)[..., self[name]]

    def metres(self, obs: np.ndarray, name: str) -> np.ndarray:
        """Position field ``name`` of ``obs`` (shape ``(..., dim)``) in metres -> ``(..., 3)``."""
        f = self._index[name]
        if f.scale is None:
            raise ValueError(f"{name!r} is not a position field")
        return np.asarray(obs, np.float64)[..., f.slice] * f.scale

    def split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Every field of ``obs`` by name."""
        return {f.name: np.asarray(obs)[..., f.slice] for f in self.fields}

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-entry ``(low, high)`` float32 arrays (the observation space's bounds)."""
        return self._bounds[0].copy(), self._bounds[1].copy()

    def encode(self, tool_pos: np.ndarray, tool_rot6: np.ndarray, block_pos: np.ndarray,
               block_rot6: np.ndarray, workspace_centre: np.ndarray, task_vector: np.ndarray) -> np.ndarray:
        """Build an observation from world-frame quantities.

        Args:
            tool_pos: ``(3,)`` tool point, metres.
            tool_rot6: ``(6,)`` tool orientation (x axis then y axis, world frame).
            block_pos: ``(NUM_BLOCKS, 3)`` block centres, metres.
            block_rot6: ``(NUM_BLOCKS, 6)`` block orientations.
            workspace_centre: ``(3,)`` centre of the workspace box, metres.
            task_vector: the task encoding, Reach ``(3,)`` (one-hot), PushNext ``(6,)`` (two one-hots).
        Returns:
            ``(dim,)`` float32, clipped to :meth:`bounds`.
        """
        block_pos = np.asarray(block_pos, np.float64)
        rel_m = block_pos - np.asarray(tool_pos, np.float64)
        rel = rel_m / STATE_POSITION_SCALE
        ee = (np.asarray(tool_pos, np.float64) - workspace_centre) / STATE_POSITION_SCALE
        task_vector = np.asarray(task_vector, np.float64)
        chosen = [int(np.argmax(task_vector[i:i + NUM_BLOCKS])) for i in range(0, len(task_vector), NUM_BLOCKS)]
        if self.task == REACH:
            goal = [rel_m[chosen[0]] / GOAL_POSITION_SCALE]
        else:
            push, partner = block_pos[chosen[0]], block_pos[chosen[1]]
            to_approach = approach_point(push, partner) - tool_pos
            goal = [rel_m[chosen[0]] / GOAL_POSITION_SCALE, (partner - push) / GOAL_POSITION_SCALE,
                    to_approach / GOAL_POSITION_SCALE, np.clip(to_approach / FINE_POSITION_SCALE, -1.0, 1.0)]
        obs = np.concatenate([np.concatenate([rel, block_rot6], axis=1).ravel(), ee, tool_rot6, task_vector, *goal])
        return np.clip(obs.astype(np.float32), *self._bounds)

    def markdown_table(self) -> str:
        """The layout as a Markdown table (indices, name, unit, frame, meaning)."""
        lines = [f"`{self.task}`: {self.dim} entries.", "",
                 "| indices | field | unit | frame | meaning |", "|---|---|---|---|---|"]
        for f in self.fields:
            lines.append(f"| {f.start}-{f.start + f.size - 1} | `{f.name}` | {f.unit} | {f.frame} | {f.description} |")
        return "\n".join(lines)


#: The goal offsets that follow the one-hots: the chosen blocks' positions, read out for the policy.
GOAL_FIELDS = {
    REACH: [("target_pos", "world axes, from the tool point", "target block centre minus tool point")],
    PUSH_NEXT: [("push_pos", "world axes, from the tool point", "block-to-push centre minus tool point"),
                ("next_to_pos", "world axes, from the block to push",
                 "partner block centre minus block-to-push centre"),
                ("approach_pos", "world axes, from the tool point",
                 "where the push starts (9 cm behind the block to push, on the line from its partner, "
                 "1 cm below its centre) minus tool point")],
}

#: Magnified, clipped copies of goal offsets (no ``scale``: beyond the clip they do not give metres).
FINE_FIELDS = {
    PUSH_NEXT: [("approach_fine", "world axes, from the tool point",
                 "`approach_pos` in 2 cm units, each entry clipped to [-1, 1]")],
}


def approach_point(push: np.ndarray, partner: np.ndarray) -> np.ndarray:
    """PushNext: where the tool point starts pushing ``push`` (3,) towards ``partner`` (3,), metres:
    :data:`PUSH_APPROACH_DISTANCE` behind it on the horizontal line from ``partner``, at
    :data:`PUSH_HEIGHT` relative to its centre."""
    push, partner = np.asarray(push, np.float64), np.asarray(partner, np.float64)
    line = partner[:2] - push[:2]
    direction = line / max(float(np.linalg.norm(line)), 1e-9)
    return np.array([*(push[:2] - PUSH_APPROACH_DISTANCE * direction), push[2] + PUSH_HEIGHT])


def _build(task: str, task_fields: list[tuple[str, str]]) -> ObservationLayout:
    raw: list[Field] = []
    state_bounds = (-POSITION_BOUND_M / STATE_POSITION_SCALE, POSITION_BOUND_M / STATE_POSITION_SCALE)
    goal_bounds = (-POSITION_BOUND_M / GOAL_POSITION_SCALE, POSITION_BOUND_M / GOAL_POSITION_SCALE)
    for i, colour in enumerate(BLOCK_COLOURS):
        raw.append(Field(f"block_{i}_pos", 3, "m", "world axes, from the tool point",
                         f"{colour} block centre minus tool point", *state_bounds, scale=STATE_POSITION_SCALE))
        raw.append(Field(f"block_{i}_rot", 6, "1", "world",
                         f"{colour} block x axis then y axis (rotation-matrix columns 0, 1)", -1.0, 1.0))
    raw.append(Field("ee_pos", 3, "m", "world axes, from the workspace box centre",
                     "tool point minus workspace centre", *state_bounds, scale=STATE_POSITION_SCALE))
    raw.append(Field("ee_rot", 6, "1", "world", "tool x axis then y axis (held pointing down)", -1.0, 1.0))
    for name, description in task_fields:
        raw.append(Field(name, NUM_BLOCKS, "1", "-", description, 0.0, 1.0))
    for name, frame, description in GOAL_FIELDS[task]:
        raw.append(Field(name, 3, "0.1 m", frame, description, *goal_bounds, scale=GOAL_POSITION_SCALE))
    for name, frame, description in FINE_FIELDS.get(task, []):
        raw.append(Field(name, 3, "0.02 m, clipped", frame, description, -1.0, 1.0))
    fields, start = [], 0
    for f in raw:
        fields.append(dataclasses.replace(f, start=start))
        start += f.size
    return ObservationLayout(task, tuple(fields))


@lru_cache(maxsize=None)
def observation_layout(task: str) -> ObservationLayout:
    """The observation layout of ``task`` (``"KukaReach-v0"`` or ``"KukaPushNext-v0"``)."""
    if task == REACH:
        return _build(task, [("target", "one-hot of the block to reach")])
    if task == PUSH_NEXT:
        return _build(task, [("push", "one-hot of the block to push"),
                             ("next_to", "one-hot of the block it must end up next to")])
    raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")


def one_hot(index: int, size: int = NUM_BLOCKS) -> np.ndarray:
    vector = np.zeros(size, np.float32)
    vector[index] = 1.0
    return vector
