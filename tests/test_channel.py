"""Unix socket attach points: 0600 whatever the umask, and never replacing what is not a socket."""
import os
import stat

import pytest

from wire.channel import Channel, Listener


def test_listener_socket_is_0600_under_umask_000(tmp_path):
    old = os.umask(0)
    try:
        listener = Listener(str(tmp_path / "bus.sock"))
    finally:
        os.umask(old)
    try:
        assert stat.S_IMODE(os.lstat(tmp_path / "bus.sock").st_mode) == 0o600
        client = Channel.connect(str(tmp_path / "bus.sock"))
        server = listener.accept()
        client.send(b"x")
        assert server.recv() == b"x"
    finally:
        listener.close()
    assert not (tmp_path / "bus.sock").exists()


def test_a_regular_file_at_the_socket_path_is_refused_and_kept(tmp_path):
    path = tmp_path / "bus.sock"
    path.write_text("notes")
    with pytest.raises(ValueError, match="not a socket"):
        Listener(str(path))
    assert path.read_text() == "notes"


def test_a_stale_socket_is_replaced(tmp_path):
    path = str(tmp_path / "bus.sock")
    first = Listener(path)
    first.sock.close()                          # a dead server's socket file stays behind
    second = Listener(path)
    try:
        assert stat.S_ISSOCK(os.lstat(path).st_mode)
    finally:
        second.close()
