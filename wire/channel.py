"""Message channels between the run's processes: AF_UNIX SOCK_SEQPACKET, one message per packet.

Ordering and delivery: reliable, in order, message boundaries kept (SEQPACKET). A channel is made
from an inherited file descriptor (the launcher's socketpairs) or by connecting to / listening on a
filesystem path (a board run on its own, a conformance test aimed at it). A peer that goes away
shows as `ChannelClosed`, so every process notices a dead neighbour and ends instead of hanging.
"""
from __future__ import annotations

import os
import socket
import stat

MAX_PACKET = 1 << 16


class ChannelClosed(Exception):
    """The peer closed its end (its process ended or crashed)."""


class Channel:
    def __init__(self, sock: socket.socket, name: str = ""):
        self.sock = sock
        self.name = name

    @classmethod
    def from_fd(cls, fd: int, name: str = "") -> "Channel":
        return cls(socket.socket(fileno=fd), name)

    @classmethod
    def connect(cls, path: str, name: str = "") -> "Channel":
        s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        s.connect(path)
        return cls(s, name)

    @staticmethod
    def pair(name: str = "") -> tuple["Channel", "Channel"]:
        a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        return Channel(a, name), Channel(b, name)

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except (BrokenPipeError, ConnectionResetError) as exc:
            raise ChannelClosed(self.name) from exc

    def recv(self) -> bytes:
        try:
            data = self.sock.recv(MAX_PACKET)
        except ConnectionResetError as exc:
            raise ChannelClosed(self.name) from exc
        if not data:
            raise ChannelClosed(self.name)
        return data

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


class Listener:
    """A SEQPACKET server socket on a path, mode 0600 whatever the umask; removes the path when
    closed. A stale socket at the path is replaced; anything else there is refused (ValueError)."""

    def __init__(self, path: str):
        self.path = path
        try:
            st = os.lstat(path)
        except FileNotFoundError:
            pass
        else:
            if not stat.S_ISSOCK(st.st_mode):
                raise ValueError(f"{path}: exists and is not a socket (not replaced)")
            os.unlink(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        old = os.umask(0o177)                 # the socket file is created by bind: 0600
        try:
            self.sock.bind(path)
        finally:
            os.umask(old)
        self.sock.listen(4)
        self._ino = os.lstat(path).st_ino

    def fileno(self) -> int:
        return self.sock.fileno()

    def accept(self, name: str = "") -> Channel:
        conn, _ = self.sock.accept()
        return Channel(conn, name)

    def close(self) -> None:
        self.sock.close()
        try:                                  # only our own socket, not what replaced it since
            if os.lstat(self.path).st_ino == self._ino:
                os.unlink(self.path)
        except FileNotFoundError:
            pass
