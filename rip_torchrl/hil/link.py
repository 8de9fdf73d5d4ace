"""The host's end of the serial link, on pyserial: a real port (`/dev/ttyACM0`), QEMU's TCP serial
(`socket://127.0.0.1:PORT`) or a loopback (`loop://`), all through `serial.serial_for_url`."""

from __future__ import annotations

import contextlib
import signal
import time
from collections import deque
from typing import TypeVar

import serial

from rip_torchrl.errors import RipError
from rip_torchrl.hil.protocol import (
    PROTOCOL_VERSION,
    Command,
    CommandMessage,
    Excite,
    FrameDecoder,
    LinkCounters,
    Message,
    Ready,
    Status,
    encode_frame,
)

DEFAULT_BAUDRATE = 115200
# How long a command waits for each reply still owed to an earlier command (a keepalive PING sent without
# waiting) before it takes that command as lost on the wire; replies come in order within milliseconds.
EARLIER_REPLY_TIMEOUT = 1.0
MessageT = TypeVar("MessageT")


class LinkError(RipError, RuntimeError):
    """The link could not be opened, or the expected reply did not come."""


class TerminatedError(Exception):
    """SIGTERM arrived: unwinds like Ctrl-C, so the motor is disarmed and QEMU ended on the way out."""


def stop_on_sigterm() -> None:
    """Turn SIGTERM (a service manager, `kill`, a CI timeout) into `TerminatedError` in the main thread."""

    def stop(signal_number: int, frame: object) -> None:
        raise TerminatedError("stopped (SIGTERM)")

    signal.signal(signal.SIGTERM, stop)


class SerialLink:
    """Frames over one pyserial port. Messages that arrive while waiting for another kind are kept in
    `inbox` (telemetry, fault reports) rather than lost. The firmware answers every COMMAND and EXCITE with
    one STATUS, in order; `replies_owed` counts those not yet handed to a caller, so that `command` returns
    its own reply and not one still on its way for an earlier frame."""

    def __init__(self, port: serial.SerialBase) -> None:
        self.port = port
        self.decoder = FrameDecoder()
        self.inbox: deque[Message] = deque()
        self.frames_sent = 0
        self.replies_owed = 0

    @classmethod
    def open(cls, url: str, baudrate: int = DEFAULT_BAUDRATE, connect_timeout: float = 0.0) -> SerialLink:
        """Open `url`; retry for up to `connect_timeout` s while the other end is not listening yet (QEMU)."""
        give_up = time.monotonic() + connect_timeout
        while True:
            try:
                return cls(serial.serial_for_url(url, baudrate=baudrate, timeout=0.05, write_timeout=5.0))
            except (serial.SerialException, ValueError) as error:
                if time.monotonic() >= give_up:
                    raise LinkError(f"cannot open serial link '{url}': {error}") from None
                time.sleep(0.05)

    @property
    def counters(self) -> LinkCounters:
        """Frames received and dropped on the host side."""
        return self.decoder.counters

    def send(self, message: Message) -> None:
        self.write_raw(encode_frame(message))
        self.frames_sent += 1
        if isinstance(message, CommandMessage | Excite):
            self.replies_owed += 1

    def write_raw(self, data: bytes) -> None:
        self.port.write(data)

    def poll(self) -> None:
        """Read what has arrived into the inbox without waiting."""
        waiting = self.port.in_waiting
        if waiting:
            self.inbox.extend(self.decoder.feed(self.port.read(waiting)))

    def receive(self, timeout: float) -> Message | None:
        """The next message, or None after `timeout` s (wall clock, only a guard against a dead peer)."""
        return self._handed_out(self._next_message(timeout))

    def _handed_out(self, message: MessageT) -> MessageT:
        if isinstance(message, Status):
            self.replies_owed = max(0, self.replies_owed - 1)
        return message

    def _next_message(self, timeout: float) -> Message | None:
        give_up = time.monotonic() + timeout
        while not self.inbox:
            data = self.port.read(max(1, self.port.in_waiting))
            if data:
                self.inbox.extend(self.decoder.feed(data))
            elif time.monotonic() >= give_up:
                return None
        return self.inbox.popleft()

    def wait_for(self, kind: type[MessageT], timeout: float, keep_others: bool = True) -> MessageT:
        """The first message of type `kind`; others stay in the inbox (in order) if `keep_others`."""
        give_up = time.monotonic() + timeout
        kept: list[Message] = []
        try:
            while True:
                for index, message in enumerate(self.inbox):
                    if isinstance(message, kind):
                        del self.inbox[index]
                        return self._handed_out(message)
                kept.extend(self.inbox)
                self.inbox.clear()
                message = self._next_message(max(0.0, give_up - time.monotonic()))
                if message is None:
                    foreign = self.counters.foreign_version
                    if foreign is not None:
                        raise LinkError(
                            f"the firmware speaks protocol version {foreign}, this host version {PROTOCOL_VERSION}: "
                            "rebuild and flash the firmware (rip-flash)"
                        )
                    raise LinkError(f"no {kind.__name__} frame within {timeout} s (host counters {self.counters})")
                self.inbox.append(message)
        finally:
            if keep_others:
                self.inbox.extendleft(reversed(kept))

    def request_ready(self, timeout: float = 5.0) -> Ready:
        """Ask for the READY frame again and return it: attach to a board that booted before the host."""
        self.command(Command.READY, timeout=timeout)
        return self.wait_for(Ready, timeout)

    def command(self, command: Command, argument: int = 0, timeout: float = 5.0) -> Status:
        """Send a command and return the firmware's STATUS reply to it (after the replies owed to earlier
        frames; one that does not come within `EARLIER_REPLY_TIMEOUT` was lost on the wire)."""
        self.send(CommandMessage(int(command), argument))
        status = self.wait_for(Status, timeout)
        while self.replies_owed:
            try:
                status = self.wait_for(Status, EARLIER_REPLY_TIMEOUT)
            except LinkError:
                self.replies_owed = 0
        return status

    def disarm(self) -> None:
        """DISARM on the way out (best effort: a link that is already gone is no error here)."""
        with contextlib.suppress(LinkError, serial.SerialException, OSError):
            self.command(Command.DISARM, timeout=1.0)

    def close(self) -> None:
        self.port.close()

    def __enter__(self) -> SerialLink:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
