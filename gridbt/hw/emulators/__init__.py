"""Real-transport stand-ins for the robot, for tests and `gridbt hw emulate` dry runs.

Each speaks the same bytes as the hardware, so the real adapters run unchanged against
them: the I/O board on a pseudo-terminal (`Ea09Emulator`), OpenRobotinoAPI 1 on a
loopback TCP port (`Api1Emulator`), a Robotino 4's REST API (`RestEmulator`) and an AXIS
camera (`VapixEmulator`) on loopback HTTP. They are written from the published protocol
descriptions, not from gridbt's adapters. `EmulatedRobot` couples one base and one camera
to gridbt's simulator.
"""

from gridbt.hw.emulators.api1_server import Api1Emulator
from gridbt.hw.emulators.ea09_pty import Ea09Emulator
from gridbt.hw.emulators.ioboard import BoardModel, BoardRequest, BoardState
from gridbt.hw.emulators.rest_server import RestEmulator, StandaloneRobot
from gridbt.hw.emulators.robot import BASES, EmulatedRobot, SimBridge
from gridbt.hw.emulators.vapix_server import VapixEmulator, encode_bmp, synthetic_floor

__all__ = [
    "BASES", "Api1Emulator", "BoardModel", "BoardRequest", "BoardState", "Ea09Emulator",
    "EmulatedRobot", "RestEmulator", "SimBridge", "StandaloneRobot", "VapixEmulator",
    "encode_bmp", "synthetic_floor",
]
