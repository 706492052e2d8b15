"""Bit flips in an episode bag's data file: refused, harmless, or silently read as other data.

    source tools/env.sh && python benchmarks/bench_bitflips.py [--trials 200] [--baseline-trials 30] [--seed 0]

Builds one realistic Kuka-Reach recorder bag (the synthetic operator, closed
loop through the teleop mapping into the simulator library, as ``demo_recorder``
records it: a 90 Hz controller pose stream, the clutch, the commands and the
transitions at the control rate, the episode summary, the recorder's metadata),
with ``EpisodeBagWriter`` in both storages (mcap through the ``mcap`` library,
every CRC on) and, as the baseline, with rosbags' own mcap writer (CRC 0
everywhere, what ``EpisodeBagWriter`` used before it stored checksums).
Then, per bag and per k in (1, 3, 10), seeded trials each flip k distinct random
bits of a copy of the data file and load it as the learner does
(``read_bag``):

* refused: the load raised BagError (a checksum, or the reader, caught it);
* identical: it loaded and its decoded episodes equal the original's (the
  flips hit bytes the episodes do not depend on);
* silent: it loaded and the episodes differ. This must be 0 for
  EpisodeBagWriter's bags (the script exits 1 otherwise).
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from report import markdown_table, write_section  # noqa: E402

FLIPS = (1, 3, 10)
POSE_HZ = 90


def recorder_messages(seed: int) -> tuple[list[tuple[str, str, int, bytes]], dict[str, object]]:
    """The messages (topic, type, stamp ns, CDR) and metadata of one Kuka-Reach recorder episode.

    The synthetic operator drives the simulator library through the teleop mapping, as
    ``demo_recorder`` does over ROS: every accepted pose, each clutch change, each command
    and each transition is recorded, then the episode summary.
    """
    import gymnasium as gym

    import dac_kuka_sim  # noqa: F401  (registers the environments)
    from dac_kuka_sim.layout import LAYOUT_VERSION

    from dac_ros.bags import typestore
    from dac_ros.synthetic_operator import SyntheticOperator
    from dac_ros.teleop import TeleopConfig, TeleopMapper

    ts = typestore()
    T = ts.types
    start = 1_700_000_000 * 10**9

    def header(t: float, frame: str = "world"):
        ns = start + int(t * 1e9)
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                        frame_id=frame)

    def add(topic: str, msgtype: str, t: float, msg) -> None:
        messages.append((topic, msgtype, start + int(t * 1e9), bytes(ts.serialize_cdr(msg, msgtype))))

    env = gym.make("dac_kuka_sim/KukaReach-v0")
    sim = env.unwrapped
    obs, info = env.reset(seed=seed)
    operator = SyntheticOperator(task="KukaReach-v0", seed=seed)
    mapper = TeleopMapper(TeleopConfig(max_step=sim.max_step))
    period = 1.0 / sim.control_hz
    messages: list[tuple[str, str, int, bytes]] = []
    t, next_tick, step, clutch_was = 0.0, period, 0, None
    operator.observe(obs, episode_id=0, now=t)
    while True:
        position, quaternion, clutch = operator.sample(t)
        if clutch != clutch_was:
            mapper.set_clutch(clutch)
            add("/controller_clutch", "std_msgs/msg/Bool", t, T["std_msgs/msg/Bool"](data=bool(clutch)))
            clutch_was = clutch
        if mapper.add_pose(t, position, quaternion) is None:
            add("/controller_pose", "geometry_msgs/msg/PoseStamped", t, T["geometry_msgs/msg/PoseStamped"](
                header=header(t, "tracker"), pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](*map(float, position)),
                    orientation=T["geometry_msgs/msg/Quaternion"](*map(float, quaternion)))))
        t += 1.0 / POSE_HZ
        if t < next_tick:
            continue
        next_tick += period
        displacement, _ = mapper.tick(t)
        velocity = displacement / period
        add("/delta_twist_cmds", "geometry_msgs/msg/TwistStamped", t, T["geometry_msgs/msg/TwistStamped"](
            header=header(t), twist=T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](*map(float, velocity)),
                angular=T["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0))))
        next_obs, reward, terminated, truncated, info = env.step((displacement / sim.max_step).astype(np.float32))
        add("/transition", "dac_msgs/msg/Transition", t, T["dac_msgs/msg/Transition"](
            header=header(t), episode_id=0, step=step, task="KukaReach-v0", observation=obs,
            action=np.asarray(info["applied_action"], np.float32), next_observation=next_obs, reward=float(reward),
            terminated=bool(terminated), truncated=bool(truncated)))
        step, obs = step + 1, next_obs
        operator.observe(obs, episode_id=0, now=t)
        if terminated or truncated:
            break
    env.close()
    add("/episode_summary", "dac_msgs/msg/EpisodeSummary", t + 1e-3, T["dac_msgs/msg/EpisodeSummary"](
        header=header(t), episode_id=0, task="KukaReach-v0", target=int(info["target"]), length=step,
        success=bool(info["success"]), episode_return=float(info["success"]), evaluation=False))
    metadata = {"task": "KukaReach-v0", "operator": "synthetic", "episode_id": 0,
                "observation_layout": LAYOUT_VERSION, "target": int(info["target"]),
                "success": bool(info["success"]), "length": step,
                "ended_by": "terminated" if terminated else "truncated"}
    return messages, metadata


def write_bag(path: Path, writer: str, messages, metadata) -> Path:
    """The bag at ``path``, written by ``writer``: ``mcap`` / ``sqlite3`` (EpisodeBagWriter) or ``rosbags``."""
    if writer == "rosbags":
        from rosbags.rosbag2 import StoragePlugin, Writer

        from dac_ros.bags import typestore

        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
            connections = {}
            for topic, msgtype, stamp, cdr in messages:
                if topic not in connections:
                    connections[topic] = bag.add_connection(topic, msgtype, typestore=typestore())
                bag.write(connections[topic], stamp, cdr)
            for key, value in metadata.items():
                bag.set_custom_data(key, str(value))
        return path
    from dac_ros.bags import EpisodeBagWriter

    bag = EpisodeBagWriter(path, storage=writer)
    for topic, msgtype, stamp, cdr in messages:
        bag.write(topic, msgtype, stamp, cdr)
    return bag.close(metadata)


def decoded(bag: Path) -> list:
    from dac_ros.bags import read_bag

    return [(e.topic, e.episode_id, e.task, e.observations.tobytes(), e.actions.tobytes(),
             e.next_observations.tobytes(), e.rewards.tobytes(), e.terminated, e.truncated, e.success, e.target)
            for e in read_bag(bag).episodes]


def trial(bag: Path, work: Path, flips: int, rng: np.random.Generator, original: list) -> str:
    from dac_ros.bags import BagError

    copy = work / bag.name
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(bag, copy)
    [data_file] = [p for p in copy.iterdir() if p.suffix in (".mcap", ".db3")]
    data = bytearray(data_file.read_bytes())
    for bit in rng.choice(len(data) * 8, size=flips, replace=False):
        data[bit // 8] ^= 1 << (bit % 8)
    data_file.write_bytes(bytes(data))
    try:
        loaded = decoded(copy)
    except BagError:
        return "refused"
    return "identical" if loaded == original else "silent"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=200, help="trials per k for EpisodeBagWriter's bags")
    parser.add_argument("--baseline-trials", type=int, default=30,
                        help="trials per k for the baseline bag (each loads the whole bag: slower)")
    parser.add_argument("--seed", type=int, default=0, help="seeds the episode and the bit positions")
    parser.add_argument("--no-report", action="store_true", help="print the table only")
    args = parser.parse_args()

    t0 = time.monotonic()
    messages, metadata = recorder_messages(args.seed)
    writers = [("mcap", "EpisodeBagWriter, mcap", args.trials),
               ("sqlite3", "EpisodeBagWriter, sqlite3", args.trials),
               ("rosbags", "baseline: rosbags' mcap writer (no checksums)", args.baseline_trials)]
    rows, raw = [], {"seed": args.seed, "messages": len(messages), "results": []}
    with tempfile.TemporaryDirectory() as tmp:
        for writer, label, trials in writers:
            bag = write_bag(Path(tmp) / writer / "episode_000000", writer, messages, metadata)
            size = sum(p.stat().st_size for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))
            original = decoded(bag)
            assert original, f"{bag} holds no complete episode"
            for flips in FLIPS:
                rng = np.random.default_rng([args.seed, flips, len(writer)])
                counts = {"refused": 0, "identical": 0, "silent": 0}
                for _ in range(trials):
                    counts[trial(bag, Path(tmp) / "work", flips, rng, original)] += 1
                rows.append([label, f"{size / 1024:.0f} KiB", flips, trials, counts["refused"], counts["identical"],
                             counts["silent"]])
                raw["results"].append({"writer": writer, "bytes": size, "flips": flips, "trials": trials, **counts})
                print(f"  {label}, {flips} flips: {counts}", flush=True)
    elapsed = time.monotonic() - t0
    table = markdown_table(["bag written by", "data file", "bits flipped", "trials", "refused on load",
                            "loaded, identical", "loaded, different (silent)"], rows)
    print(table)
    ours_silent = sum(r["silent"] for r in raw["results"] if r["writer"] != "rosbags")
    print(f"silent with EpisodeBagWriter: {ours_silent} ({elapsed:.0f} s)")
    if not args.no_report:
        command = (f"python benchmarks/bench_bitflips.py --trials {args.trials} "
                   f"--baseline-trials {args.baseline_trials} --seed {args.seed}")
        body = (f"`{command}` ({elapsed:.0f} s). One Kuka-Reach recorder episode ({len(messages)} messages: "
                f"{int(metadata['length'])} transitions, their commands, a {POSE_HZ} Hz controller pose stream "
                "from the synthetic operator, the clutch, the summary), written three ways; each trial flips "
                "k distinct random bits in a copy of the data file and loads it with `read_bag`, as the learner "
                "and `dac_bag` do. *Identical*: the decoded episodes equal the original's; *silent*: they "
                "loaded and differ.\n\n" + table
                + "\n\nEpisodeBagWriter's mcap files are written by the `mcap` library with every MCAP CRC on "
                "(chunks, data section, summary; chunks zstd-compressed) and its sqlite3 files get a SHA-256 "
                "beside them; `read_bag` checks them before decoding (the `mcap` library validates the chunk and "
                "data-section CRCs, `dac_ros.bags.mcap_check` the summary CRC, which the library does not, and "
                "the bytes no CRC covers), so every flip is refused, also those the episodes would not have "
                "noticed (in a pose message, say): the bag is damaged all the same. The baseline stores CRC 0 "
                "everywhere: most flips load, and some load as different data.")
        write_section("reliability_bitflips", "Reliability: bit flips in episode bags", body, raw)
    return 0 if ours_silent == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
