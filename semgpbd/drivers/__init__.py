"""Device interfaces (one ABC per kind), their lifecycle, and byte transports."""

from semgpbd.drivers.arm import ArmMode, ArmState, Pose, RobotArm
from semgpbd.drivers.device import Device, DeviceInfo, Health, open_devices
from semgpbd.drivers.emg import EmgChunk, EmgSource
from semgpbd.drivers.force import ForceSensor, Wrench
from semgpbd.drivers.gripper import GraspState, Gripper, GripperLimits, GripperState
from semgpbd.drivers.hand import FINGERTIPS, RobotHand
from semgpbd.drivers.teleop import TeleopInput, TeleopSample
from semgpbd.drivers.vibrotactile import Pattern, Pulse, Vibrotactile

#: kind name → interface class
INTERFACES = {
    "emg": EmgSource, "vibrotactile": Vibrotactile, "gripper": Gripper, "arm": RobotArm,
    "hand": RobotHand, "force": ForceSensor, "teleop": TeleopInput,
}

__all__ = ["ArmMode", "ArmState", "Pose", "RobotArm", "Device", "DeviceInfo", "Health",
           "open_devices", "EmgChunk", "EmgSource", "ForceSensor", "Wrench", "GraspState",
           "Gripper", "GripperLimits", "GripperState", "FINGERTIPS", "RobotHand", "TeleopInput",
           "TeleopSample", "Pattern", "Pulse", "Vibrotactile", "INTERFACES"]
