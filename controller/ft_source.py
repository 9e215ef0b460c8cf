"""Force/torque readings from outside the process: the source interface the EGM guide reads, and a UDP stream.

`FtSource` is what the PC side needs of a sensor: the samples that arrived since it last asked. `UdpFtSource`
reads this project's datagram (`FT_DATAGRAM`, little-endian, 72 bytes), which the virtual IRC5 streams
(sim/virtual_irc5.py):

    magic b"VFT1" | kind u32 | sequence u64 | sample time [s] f64 | Fx Fy Fz [N] f64 | Tx Ty Tz [N·m] f64

kind 0 is a sample (sensor frame, as the sensor reports it), kind 1 the hands-off reading the robot side tared
with (the mean of its hands-off samples: an interface box's "tare" button). A real Robotiq FT300 streams its
own serial format (Robotiq's FT300 manual, "data stream" mode); a source for it implements the same `drain`.

A datagram that is not 72 bytes, has another magic or kind, a non-finite value, or a sequence number not above
the last one is counted (`malformed`, `out_of_order`) and dropped: a stream never crashes its reader.
"""

from __future__ import annotations

import math
import socket
import struct
from typing import NamedTuple, Protocol

import numpy as np

FT_DATAGRAM = struct.Struct("<4sIQd6d")
FT_MAGIC = b"VFT1"
KIND_SAMPLE, KIND_TARE = 0, 1


class FtSample(NamedTuple):
    seq: int
    t_sample_s: float  # when the sensor took it (the robot's clock) [s]
    w_sensor: np.ndarray  # (6,) [F; T] in the sensor frame [N, N·m]
    kind: int = KIND_SAMPLE


def encode(seq: int, t_sample_s: float, w_sensor: np.ndarray, kind: int = KIND_SAMPLE) -> bytes:
    """One datagram of the stream."""
    return FT_DATAGRAM.pack(FT_MAGIC, kind, seq, t_sample_s, *np.asarray(w_sensor, float).tolist())


def decode(data: bytes) -> FtSample | None:
    """The sample in a datagram, or None if it is not a well-formed one."""
    if len(data) != FT_DATAGRAM.size:
        return None
    magic, kind, seq, t, *w = FT_DATAGRAM.unpack(data)
    if magic != FT_MAGIC or kind not in (KIND_SAMPLE, KIND_TARE) or not all(map(math.isfinite, (t, *w))):
        return None
    return FtSample(seq, t, np.array(w), kind)


class FtSource(Protocol):
    def drain(self) -> list[FtSample]:
        """The samples that arrived since the last call, oldest first (possibly none)."""
        ...

    def close(self) -> None: ...


class UdpFtSource:
    """The FT stream on a local UDP port (module docstring)."""

    def __init__(self, port: int, host: str = "127.0.0.1") -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.received = 0
        self.malformed = 0
        self.out_of_order = 0
        self._last_seq = -1

    def drain(self) -> list[FtSample]:
        out = []
        while True:
            try:
                data = self.sock.recv(256)
            except (BlockingIOError, InterruptedError):
                return out
            sample = decode(data)
            if sample is None:
                self.malformed += 1
            elif sample.seq <= self._last_seq:
                self.out_of_order += 1
            else:
                self._last_seq = sample.seq
                self.received += 1
                out.append(sample)

    def close(self) -> None:
        self.sock.close()
