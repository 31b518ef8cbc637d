"""terresoro.link: the host's end of the serial line to the TerreSoRo firmware.

    from terresoro.link import RobotLink
    with RobotLink.open("/dev/ttyACM0") as link:          # handshake + gait library check
        plan_id = link.send_plan([("T1", 3), ("R", 2)])
        end, events = link.wait_plan_end(plan_id, timeout=30)

See docs/host-link.md. Ground floor: imports nothing of plan, localize or anything above.
"""
from terresoro.link.errors import (CommandRejected, FirmwareNotFound, FirmwareReset, LibraryMismatch,
                                   LinkError, LinkTimeout, PortLost)
from terresoro.link.messages import LinkEvent
from terresoro.link.native import NativeFirmware, find_binary
from terresoro.link.planfile import PlanFile, PlanFileError, load_plan_file
from terresoro.link.robot import DEFAULT_LIBRARY, RobotLink
from terresoro.link.runner import PlanRun, run_plan

__all__ = ["RobotLink", "LinkEvent", "NativeFirmware", "find_binary", "run_plan", "PlanRun",
           "load_plan_file", "PlanFile", "PlanFileError", "DEFAULT_LIBRARY",
           "LinkError", "LinkTimeout", "CommandRejected", "FirmwareReset", "PortLost",
           "LibraryMismatch", "FirmwareNotFound"]
