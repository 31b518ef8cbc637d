"""What can go wrong on the link, each as its own exception so callers can react differently."""
from __future__ import annotations


class LinkError(Exception):
    """Base of every failure the link reports."""


class LinkTimeout(LinkError):
    """No reply to a command within the timeout, after all resends."""


class CommandRejected(LinkError):
    """The firmware answered a command with a Nack."""

    def __init__(self, command: str, error: str, detail: int, seq: int):
        from terresoro.link.messages import error_name  # late: keeps this module import-light
        self.command = command
        self.error = error if isinstance(error, str) else error_name(error)
        self.detail = detail
        self.seq = seq
        super().__init__(f"firmware rejected {command} (seq {seq}): {self.error}, detail {detail}")


class FirmwareReset(LinkError):
    """The firmware restarted (a BOOT event) while a plan was running: the plan is gone."""


class PortLost(LinkError):
    """The serial port went away: end of file, a read/write error, or the firmware process died."""


class LibraryMismatch(LinkError):
    """The firmware carries another gait library than the host's file (or plan) expects."""

    def __init__(self, source: str, expected: int, firmware: int):
        self.source = source
        self.expected = expected
        self.firmware = firmware
        super().__init__(f"gait library mismatch: {source} has hash 0x{expected:08x},"
                         f" the firmware carries 0x{firmware:08x}; flash the firmware built from"
                         f" that library or plan with the firmware's library")


class FirmwareNotFound(LinkError):
    """The native firmware binary does not exist; the message says how to build it."""
