"""The PyBullet world: a Kuka IIWA on a table with three blocks, and its Cartesian controller.

Assets come from ``pybullet_data``: ``kuka_iiwa/model.urdf`` (7 revolute joints,
fixed base), ``table/table.urdf``, ``cube_small.urdf`` (5 cm, 0.1 kg) and
``plane.urdf`` as the floor. The world frame is the Kuka base's: the robot
stands on the table top at the origin, the table surface is z = 0.

Control (one call of :meth:`KukaScene.move_tool` per control step):

1. the tool target is the tool point's *measured* position plus the commanded
   displacement, clipped to the workspace box. No target is stored between
   steps, so nothing the policy cannot see can drift away from the arm;
2. inverse kinematics for that target with the tool pointing straight down
   (pybullet's damped least squares with a small damping of 0.01, which
   converges to the exact pose in one call; pybullet's null-space variant was
   measured to leave 10-45% of a 3 cm step unreached), clipped to the joint
   limits less 0.01 rad. The workspace box and the start pose are chosen so
   that the solution stays at least 0.11 rad inside every limit;
3. joint position control (gain 0.3) for ``substeps`` physics steps.

The scene's state is saved once after loading and restored at every reset,
so an episode does not depend on what ran before it in the same process.
"""
from __future__ import annotations

import math
import os
from functools import cached_property
from pathlib import Path

import numpy as np
import pybullet as p
import pybullet_data

from .config import SimConfig
from .layout import NUM_BLOCKS

#: Link index of the IIWA's last link (link 7, the flange).
EE_LINK = 6
#: Tool point: this far beyond link 7's frame along its z axis (the flange face).
TOOL_OFFSET = 0.045
#: Tool orientation held by the controller: pointing straight down.
TOOL_DOWN = p.getQuaternionFromEuler([0.0, -math.pi, 0.0])
#: Where table/table.urdf is loaded so that its top surface is at z = 0.
TABLE_POSITION = (0.45, 0.0, -0.625)
#: Half extents (x, y) of the table top, around TABLE_POSITION's (x, y).
TABLE_HALF_EXTENTS = (0.75, 0.5)
FLOOR_Z = -0.625
#: Half the edge of a block (cube_small.urdf is a 5 cm cube).
BLOCK_HALF_SIZE = 0.025
#: Lateral friction of the blocks (cube_small.urdf says 1.0). pybullet multiplies the two bodies'
#: coefficients, so block on table is 0.5: a block pushed anywhere on its side slides instead of
#: tipping over (with 1.0 it tips when pushed above half its height).
BLOCK_FRICTION = 0.5
BLOCK_RGBA = ((0.85, 0.15, 0.15, 1.0), (0.15, 0.7, 0.2, 1.0), (0.15, 0.3, 0.9, 1.0))
#: The IIWA's joint names in model.urdf, joint index order.
JOINT_NAMES = tuple(f"lbr_iiwa_joint_{i}" for i in range(1, 8))
#: render()'s fixed camera (and the GUI's initial view): looking at this point from the front right.
CAMERA_TARGET, CAMERA_DISTANCE, CAMERA_YAW, CAMERA_PITCH = (0.42, 0.0, 0.22), 1.3, 45.0, -28.0
IK_DAMPING = 0.01
IK_LIMIT_MARGIN = 0.01
# A bent-elbow guess from which IK finds the start pose on the elbow-up branch.
_START_GUESS = (0.0, 0.6, 0.0, -1.5, 0.0, 1.0, 0.0)


def rot6(quaternion) -> np.ndarray:
    """``(6,)`` first two columns (x axis, y axis) of the rotation matrix of an xyzw quaternion."""
    m = p.getMatrixFromQuaternion(quaternion)
    return np.array((m[0], m[3], m[6], m[1], m[4], m[7]))


def _link_meshes(body: int, client: int) -> list[str]:
    """The absolute path of each visual mesh of ``body`` (base first), as STL where the URDF's
    folder has one (every viewer reads STL)."""
    meshes = []
    for shape in sorted(p.getVisualShapeData(body, physicsClientId=client), key=lambda v: v[1]):
        path = Path(shape[4].decode())
        stl = path.with_suffix(".stl")
        meshes.append(str(stl if stl.exists() else path))
    return meshes


class KukaScene:
    """Owns one pybullet physics client with the arm, the table and the blocks."""

    def __init__(self, config: SimConfig):
        self.config = config
        if config.gui and not os.environ.get("DISPLAY"):
            raise RuntimeError("gui=True needs a display (DISPLAY is not set)")
        self.client = p.connect(p.GUI if config.gui else p.DIRECT)
        if self.client < 0:
            raise RuntimeError("could not connect to pybullet" + (" GUI" if config.gui else ""))
        c = self.client
        try:
            p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
            p.setPhysicsEngineParameter(fixedTimeStep=config.physics_dt, numSubSteps=0,
                                        deterministicOverlappingPairs=1, physicsClientId=c)
            p.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
            if config.gui:
                p.configureDebugVisualizer(p.COV_ENABLE_GUI, 0, physicsClientId=c)
                p.resetDebugVisualizerCamera(CAMERA_DISTANCE, CAMERA_YAW, CAMERA_PITCH, CAMERA_TARGET,
                                             physicsClientId=c)
            p.loadURDF("plane.urdf", [0.0, 0.0, FLOOR_Z], useFixedBase=True, physicsClientId=c)
            self.table = p.loadURDF("table/table.urdf", TABLE_POSITION, useFixedBase=True, physicsClientId=c)
            self.kuka = p.loadURDF("kuka_iiwa/model.urdf", [0.0, 0.0, 0.0], useFixedBase=True, physicsClientId=c)
            self.num_joints = p.getNumJoints(self.kuka, physicsClientId=c)
            infos = [p.getJointInfo(self.kuka, j, physicsClientId=c) for j in range(self.num_joints)]
            self.joint_lower = np.array([info[8] for info in infos])
            self.joint_upper = np.array([info[9] for info in infos])
            self._joint_indices = list(range(self.num_joints))
            self.blocks = []
            for i in range(NUM_BLOCKS):
                block = p.loadURDF("cube_small.urdf", [0.5, 0.2 * (i - 1), BLOCK_HALF_SIZE], physicsClientId=c)
                p.changeVisualShape(block, -1, rgbaColor=BLOCK_RGBA[i], physicsClientId=c)
                p.changeDynamics(block, -1, lateralFriction=BLOCK_FRICTION, physicsClientId=c)
                self.blocks.append(block)
            self._gains = [config.position_gain] * self.num_joints
            self._forces = [config.max_joint_force] * self.num_joints
            self._zeros = [0.0] * self.num_joints
            self.workspace_low = np.array(config.workspace_low, dtype=np.float64)
            self.workspace_high = np.array(config.workspace_high, dtype=np.float64)
            self.start_joints = self._solve_start_pose(np.array(config.start_position, dtype=np.float64))
            self._set_joints(self.start_joints)
            self._command_joints(self.start_joints)
            self._initial_state = p.saveState(physicsClientId=c)
        except Exception:
            p.disconnect(physicsClientId=c)
            raise

    # -- set-up -------------------------------------------------------------------------------
    def _solve_start_pose(self, tool_position: np.ndarray) -> np.ndarray:
        """Joint angles putting the tool point at ``tool_position``, pointing down (solved to < 0.1 mm)."""
        joints = np.array(_START_GUESS)
        for _ in range(100):
            self._set_joints(joints)
            error = np.linalg.norm(self.tool_pose()[0] - tool_position)
            if error < 1e-4:
                return joints
            joints = self._ik(tool_position)
        raise ValueError(f"start_position {tuple(tool_position)} is not reachable pointing down "
                         f"(remaining error {error:.4f} m)")

    def _set_joints(self, joints: np.ndarray) -> None:
        for j, q in enumerate(joints):
            p.resetJointState(self.kuka, j, float(q), 0.0, physicsClientId=self.client)

    def _command_joints(self, joints: np.ndarray) -> None:
        p.setJointMotorControlArray(self.kuka, self._joint_indices, p.POSITION_CONTROL,
                                    targetPositions=joints.tolist(), targetVelocities=self._zeros,
                                    positionGains=self._gains, forces=self._forces, physicsClientId=self.client)

    def _ik(self, tool_target: np.ndarray) -> np.ndarray:
        """Joint angles for the tool point at ``tool_target`` pointing down, within the joint limits."""
        # Pointing down, the tool point lies TOOL_OFFSET straight below link 7's frame.
        frame_target = (float(tool_target[0]), float(tool_target[1]), float(tool_target[2]) + TOOL_OFFSET)
        joints = p.calculateInverseKinematics(self.kuka, EE_LINK, frame_target, TOOL_DOWN,
                                              jointDamping=[IK_DAMPING] * self.num_joints,
                                              maxNumIterations=20, residualThreshold=1e-6,
                                              physicsClientId=self.client)
        return np.clip(joints, self.joint_lower + IK_LIMIT_MARGIN, self.joint_upper - IK_LIMIT_MARGIN)

    # -- episode ------------------------------------------------------------------------------
    def reset(self, block_xy: np.ndarray, block_yaw: np.ndarray) -> None:
        """Restore the saved start state, then put block ``i`` at ``block_xy[i]`` with yaw ``block_yaw[i]``."""
        c = self.client
        p.restoreState(self._initial_state, physicsClientId=c)
        self._command_joints(self.start_joints)
        for block, (x, y), yaw in zip(self.blocks, block_xy, block_yaw):
            p.resetBasePositionAndOrientation(block, [float(x), float(y), BLOCK_HALF_SIZE],
                                              p.getQuaternionFromEuler([0.0, 0.0, float(yaw)]), physicsClientId=c)
            p.resetBaseVelocity(block, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=c)

    def park_blocks(self) -> None:
        """Move the blocks to the far edge of the table, out of the arm's reach (for diagnostics)."""
        for i, block in enumerate(self.blocks):
            p.resetBasePositionAndOrientation(block, [1.1, 0.3 * (i - 1), BLOCK_HALF_SIZE], [0.0, 0.0, 0.0, 1.0],
                                              physicsClientId=self.client)

    def move_tool(self, tool_position: np.ndarray, displacement: np.ndarray, substeps: int) -> np.ndarray:
        """One control step: command ``tool_position + displacement`` (clipped to the box), run the physics.

        Args:
            tool_position: ``(3,)`` the tool point's measured position, metres.
            displacement: ``(3,)`` commanded displacement, metres.
            substeps: physics steps to run.
        Returns:
            ``(3,)`` the tool target that was commanded (after clipping to the workspace box).
        """
        target = np.clip(tool_position + displacement, self.workspace_low, self.workspace_high)
        self._command_joints(self._ik(target))
        c = self.client
        for _ in range(substeps):
            p.stepSimulation(physicsClientId=c)
        return target

    # -- state --------------------------------------------------------------------------------
    def tool_pose(self) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """The tool point (metres) and the tool's xyzw orientation, world frame."""
        state = p.getLinkState(self.kuka, EE_LINK, computeForwardKinematics=True, physicsClientId=self.client)
        frame_pos, quat = state[4], state[5]
        m = p.getMatrixFromQuaternion(quat)
        pos = np.array((frame_pos[0] + TOOL_OFFSET * m[2], frame_pos[1] + TOOL_OFFSET * m[5],
                        frame_pos[2] + TOOL_OFFSET * m[8]))
        return pos, quat

    def block_poses(self) -> tuple[np.ndarray, list[tuple[float, float, float, float]]]:
        """``(NUM_BLOCKS, 3)`` block centres and their xyzw orientations."""
        poses = [p.getBasePositionAndOrientation(b, physicsClientId=self.client) for b in self.blocks]
        return np.array([pose[0] for pose in poses]), [pose[1] for pose in poses]

    @cached_property
    def link_meshes(self) -> list[str]:
        """The arm's visual mesh files, base first (looked up once, when first drawn)."""
        return _link_meshes(self.kuka, self.client)

    def arm_link_frames(self) -> list[tuple[str, tuple, tuple]]:
        """``(mesh path, position, xyzw quaternion)`` of the base and each link, world frame: where each
        link's visual mesh is drawn (the URDF's visual origins are its link frames)."""
        c = self.client
        frames = [(self.link_meshes[0], *p.getBasePositionAndOrientation(self.kuka, physicsClientId=c))]
        for link, mesh in enumerate(self.link_meshes[1:]):
            state = p.getLinkState(self.kuka, link, computeForwardKinematics=True, physicsClientId=c)
            frames.append((mesh, state[4], state[5]))
        return frames

    def joint_states(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint positions (rad), velocities (rad/s) and applied motor torques (N m)."""
        states = p.getJointStates(self.kuka, self._joint_indices, physicsClientId=self.client)
        return (np.array([s[0] for s in states]), np.array([s[1] for s in states]),
                np.array([s[3] for s in states]))

    def render(self, width: int, height: int) -> np.ndarray:
        """``(height, width, 3)`` uint8 RGB image from a fixed camera looking over the table at the robot."""
        view = p.computeViewMatrixFromYawPitchRoll(CAMERA_TARGET, CAMERA_DISTANCE, CAMERA_YAW, CAMERA_PITCH, 0.0, 2)
        projection = p.computeProjectionMatrixFOV(50.0, width / height, 0.05, 5.0)
        renderer = p.ER_BULLET_HARDWARE_OPENGL if self.config.gui else p.ER_TINY_RENDERER
        _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection, renderer=renderer,
                                            flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=self.client)
        return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()

    def close(self) -> None:
        if self.client >= 0:
            try:
                p.disconnect(physicsClientId=self.client)
            except p.error:
                pass
            self.client = -1
