# Default parameters of the kuka_sim node (dac_kuka_sim/kuka_sim_node.py).
#   ros2 run dac_kuka_sim kuka_sim --ros-args --params-file <this file>
# Every parameter is read once at start-up. The key "kuka_sim" matches the node in the
# root namespace; use "/**/kuka_sim" for a file that also applies under /sim0, /sim1, ...
kuka_sim:
  ros__parameters:
    task: KukaReach-v0        # KukaReach-v0 or KukaPushNext-v0
    mode: lockstep            # lockstep: one step per command (training); realtime: control_hz ticks (teleop)
    seed: 0                   # seeds the generator that draws each episode's layout seed
    control_hz: 10.0          # control rate, Hz of simulated time
    substeps: 24              # physics steps per control step: physics at 240 Hz
    max_step: 0.03            # metres of tool displacement per unit action, per axis and step
    max_episode_steps: 0      # time limit in steps; 0 = task default (Reach 50, PushNext 100)
    command_timeout: 0.1      # realtime: commands older than this (s) count as zero displacement
    auto_reset: true          # start the next episode as soon as one ends
    reject_ratio: 10.0        # reject commands asking for more than this x the maximum step
    frame_id: world           # frame of published poses; commands must use it or leave it empty
    publish_clock: true       # publish /clock; with several simulators keep it on for one only
    publish_images: false     # publish camera/image_raw (rgb8)
    image_rate: 2.0           # images per second of simulated time
    image_width: 320
    image_height: 240
    gui: false                # pybullet GUI (needs a display)
