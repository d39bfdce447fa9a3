"""The Crazyflie firmware's own controllers in the loop: built from a checkout given by path
(`build`), stepped through ctypes (`Firmware`), flown on quadsim's plant beside the kernel's ports
(`crosscheck`). Nothing here is needed to fly the ports: CI and the app never build the firmware."""

from quadsim.firmware.build import Build, Firmware, build, firmware_commit, platform_of
from quadsim.firmware.crosscheck import CrossCheck, crosscheck, firmware_inputs, fly_firmware

__all__ = ["Build", "CrossCheck", "Firmware", "build", "crosscheck", "firmware_commit", "firmware_inputs",
           "fly_firmware", "platform_of"]
