"""Watch a run in a web page: live (`make sim VIEW=1`) or replayed (`python -m wire.view RUN_DIR`).

One page (wire/view_page/index.html: plain HTML, SVG and JS, nothing fetched from elsewhere) shows
the room and its obstacles, the robot at its true pose with its trail, the nine beams with the
controller's last accepted readings, the active behaviour and the blackboard (distance[], the
*_behaviour_active flags, the node table), counters, and the event log with filters.

* Replay: the page gets the run directory's files at once (/api/run: summary.json, trajectory.csv,
  sonar.csv, events.jsonl, the room) and draws any time on its slider, with play/pause.
* Live: the launcher runs this server in a thread; the world and the controller send taps
  (wire/tap.py) to a `Hub`, which keeps the newest of each and the trail and events, and each
  browser gets them as server-sent events (/api/stream) at most STREAM_HZ times a second. A slow
  browser only gets fewer, larger updates (and is told how many events it skipped); the taps
  never wait. POST /api/control (JSON, at most 4 KiB) pauses, resumes, steps, sets SPEED and
  injects faults (wire/control.py); the hub passes a checked command to the world's control pipe.

The server listens on 127.0.0.1 only, on a free port; at most MAX_CLIENTS streams at once (one
more is answered 503), at most MAX_CONNECTIONS connections (one more is closed at once), and a
connection whose first request has not come within REQUEST_TIMEOUT_S is closed: the server runs
in the launcher, so a flood of connections or a slow client must cost it no descriptor. `python -m wire.view control RUN_DIR pause|resume|step [N]|speed K`
sends a command to a live run, found through RUN_DIR/attach.json.
"""
from __future__ import annotations

import argparse
import asyncio
import collections
import csv
import json
import os
import socket
import sys
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

PAGE = Path(__file__).with_name("view_page") / "index.html"
MAX_CLIENTS = 16
MAX_CONNECTIONS = 64               # pages, their streams, commands
REQUEST_TIMEOUT_S = 10.0           # a connection's first request arrives within this
STREAM_HZ = 20
MAX_BODY = 4096
TRAIL_MAX = 50_000                 # trail points kept (20 a second: 40 virtual min at 1x)
EVENTS_KEPT = 5000
EVENTS_PER_UPDATE = 500
REPLAY_EVENTS_MAX = 100_000


class ViewError(Exception):
    """A run directory that cannot be shown (one line, exit 2)."""


def room_payload(room, sensor7: int) -> dict:
    from world.robot import sensor_mounts
    return {"room": room.to_dict(),
            "mounts": [list(m) for m in sensor_mounts(sensor7)], "body_radius": 0.15}


# ------------------------------------------------------------------------------------ replay
def replay_payload(run_dir: Path) -> dict:
    """Everything the page needs to replay a finished run, from its files alone."""
    from world.room import RoomError, load_room
    from world.snapshot import Run, SnapshotError
    try:
        run = Run(run_dir)
    except SnapshotError as exc:
        raise ViewError(str(exc)) from None
    s = run.summary
    try:
        room = load_room(s.get("room_source", s.get("room", "")))
    except RoomError as exc:
        raise ViewError(f"{run_dir}: the run's room: {exc}") from None
    with open(run_dir / "trajectory.csv") as fh:
        behaviours = [r[4] if len(r) > 4 else "" for r in list(csv.reader(fh))[1:]]
    events = []
    ev_file = run_dir / "events.jsonl"
    if ev_file.is_file():
        with open(ev_file, "rb") as fh:         # a line that is not UTF-8 JSON of an event is skipped
            for line in fh:
                if len(events) >= REPLAY_EVENTS_MAX:
                    break
                try:
                    ev = json.loads(line)
                except ValueError:
                    continue
                if isinstance(ev, dict):
                    events.append(ev)
    sensor7 = 315 if str((s.get("inputs") or {}).get("SENSOR7")).strip() == "315" else 300
    from world.plot import map_node, map_node_count
    count, seen, nodes = map_node_count(run_dir), set(), []
    for e in events:            # as trajectory.png: location.map's numbers, the closing revisits
        if e.get("kind") == "node":                                          # met again
            node = map_node(str(e.get("node", "")), count)
            nodes.append({"t": e.get("t"), "node": node, "type": e.get("type", ""),
                          "distance_to_previous": e.get("distance_to_previous"), "met_again": node in seen})
            seen.add(node)
    return {"mode": "replay", **room_payload(room, sensor7),
            "summary": s, "mission": s.get("mission"), "seed": s.get("seed"),
            "trajectory": [[*p, b] for p, b in zip(run.traj, behaviours)],
            "sonar": [[t, *d] for t, d in run.sonar], "events": events, "nodes": nodes,
            "events_total": _count_lines(ev_file), "events_shown": len(events)}


def _count_lines(path: Path) -> int:
    if not path.is_file():
        return 0
    with open(path, "rb") as fh:
        return sum(1 for _ in fh)


# -------------------------------------------------------------------------------------- live
class Hub:
    """The newest taps of a live run, its trail and its recent events, for the page; and the
    way to the world's control pipe."""

    def __init__(self, sock_address: str, static: dict, control_fd: int | None = None):
        self.static = static
        self.control_fd = control_fd
        self.lock = threading.Lock()
        self.world: dict | None = None
        self.controller: dict | None = None
        self.trail: list[list] = []
        self.events: collections.deque = collections.deque(maxlen=EVENTS_KEPT)
        self.seq = 0                       # events received so far
        self.garbage = 0                   # datagrams that were not a tap's JSON
        self.counts = {"pages": 0, "pages_refused": 0, "commands": 0, "commands_refused": 0,
                       "connections_refused": 0, "connections_timed_out": 0}
        self.ended = False
        self.clients = 0
        self.version = 0
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(sock_address)
        if not sock_address.startswith("\0"):
            os.chmod(sock_address, 0o600)
        self.sock.settimeout(0.25)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.thread = threading.Thread(target=self._receive, daemon=True, name="view-hub")
        self.thread.start()

    def _receive(self) -> None:
        while not self.ended:
            try:
                data = self.sock.recv(1 << 17)
            except socket.timeout:
                continue
            except OSError:
                return
            try:
                self.take(json.loads(data))
            except (ValueError, TypeError, KeyError, AttributeError):
                self.garbage += 1

    def take(self, msg: dict) -> None:
        events = [e for e in msg.pop("events", []) if isinstance(e, dict)]
        with self.lock:
            for ev in events:
                self.seq += 1
                self.events.append((self.seq, ev))
            if msg["src"] == "world":
                self.world = msg
                pose = msg["pose"]
                if not self.trail or self.trail[-1][0] != msg["t"]:
                    if len(self.trail) < TRAIL_MAX:
                        self.trail.append([msg["t"], *pose, msg.get("behaviour")])
            elif msg["src"] == "controller":
                self.controller = msg
            self.version += 1

    def update(self, cursor: tuple[int, int, int]) -> tuple[dict | None, tuple[int, int, int]]:
        """What a browser has not seen since `cursor` (version, trail length, event seq)."""
        version, trail_n, seq = cursor
        with self.lock:
            if version == self.version:
                return None, cursor
            new = [(s, e) for s, e in self.events if s > seq]
            skipped = max(0, len(new) - EVENTS_PER_UPDATE) + max(0, self.seq - seq - len(new))
            new = new[-EVENTS_PER_UPDATE:]
            msg = {"world": self.world, "controller": self.controller,
                   "trail": self.trail[trail_n:], "events": [e for _, e in new],
                   "skipped_events": skipped}
            return msg, (self.version, len(self.trail), self.seq)

    def control(self, cmd: dict) -> None:
        """A checked command to the world's pipe (ConfigError from check_command: HTTP 400)."""
        from wire.control import check_command
        cmd = check_command(cmd)
        if self.control_fd is None:
            raise RuntimeError("this run takes no control")
        os.write(self.control_fd, json.dumps(cmd).encode() + b"\n")

    def stats(self) -> dict:
        """summary.json `view`: what the page's clients did (none of it touches the run)."""
        return {**self.counts, "tap_updates": self.version, "tap_garbage": self.garbage}

    def end(self) -> None:
        self.ended = True
        self.version += 1
        self.sock.close()


# -------------------------------------------------------------------------------- the server
def make_app(static: dict, hub: Hub | None = None):
    from starlette.applications import Starlette
    from starlette.requests import Request
    from starlette.responses import HTMLResponse, JSONResponse, Response, StreamingResponse
    from starlette.routing import Route
    from wire.config import ConfigError

    page = PAGE.read_text()
    state = {"clients": 0}
    counts = hub.counts if hub is not None else {}

    async def index(_request: Request):
        return HTMLResponse(page)

    async def run_info(_request: Request):
        return JSONResponse(static)

    async def stream(request: Request):
        if hub is None:
            return JSONResponse({"error": "a replay has no stream"}, status_code=404)
        if state["clients"] >= MAX_CLIENTS:
            counts["pages_refused"] += 1
            return JSONResponse({"error": f"busy: {MAX_CLIENTS} pages already watch"}, status_code=503)

        async def updates():
            state["clients"] += 1
            counts["pages"] += 1
            cursor = (-1, 0, 0)
            try:
                while True:
                    msg, cursor = hub.update(cursor)
                    if msg is not None:
                        msg["ended"] = hub.ended
                        yield f"data: {json.dumps(msg, separators=(',', ':'))}\n\n"
                    if hub.ended:
                        yield f"data: {json.dumps({'ended': True})}\n\n"
                        return
                    if await request.is_disconnected():
                        return
                    await asyncio.sleep(1 / STREAM_HZ)
            finally:
                state["clients"] -= 1
        return StreamingResponse(updates(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store"})

    async def control(request: Request):
        if hub is None:
            return JSONResponse({"error": "a replay takes no control"}, status_code=404)
        body = b""
        counts["commands_refused"] += 1            # until it has been sent
        async for chunk in request.stream():
            body += chunk
            if len(body) > MAX_BODY:
                return JSONResponse({"error": f"a command is at most {MAX_BODY} bytes"}, status_code=413)
        try:
            hub.control(json.loads(body))
        except (ValueError, ConfigError) as exc:
            return JSONResponse({"error": str(exc)}, status_code=400)
        except (RuntimeError, BlockingIOError, OSError) as exc:
            return JSONResponse({"error": f"not sent: {exc}"}, status_code=503)
        counts["commands_refused"] -= 1
        counts["commands"] += 1
        return JSONResponse({"ok": True})

    async def favicon(_request: Request):
        return Response(status_code=204)

    return Starlette(routes=[Route("/", index), Route("/api/run", run_info),
                             Route("/api/stream", stream), Route("/favicon.ico", favicon),
                             Route("/api/control", control, methods=["POST"])])


def bounded_http(counts: dict):
    """uvicorn's h11 protocol with MAX_CONNECTIONS and REQUEST_TIMEOUT_S (module docstring)."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class BoundedH11(H11Protocol):
        refused = False

        def connection_made(self, transport):
            if len(self.connections) >= MAX_CONNECTIONS:
                self.refused = True
                counts["connections_refused"] = counts.get("connections_refused", 0) + 1
                transport.abort()
                return
            super().connection_made(transport)
            self.loop.call_later(REQUEST_TIMEOUT_S, self._first_request_due)

        def _first_request_due(self):
            if self.cycle is None and not self.transport.is_closing():
                counts["connections_timed_out"] = counts.get("connections_timed_out", 0) + 1
                self.transport.abort()

        def connection_lost(self, exc):
            if not self.refused:
                super().connection_lost(exc)
    return BoundedH11


class Server:
    """uvicorn on 127.0.0.1 and a free port, in a thread (the launcher's or this CLI's)."""

    def __init__(self, app, port: int = 0, counts: dict | None = None):
        import uvicorn
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))
        self.sock.listen(MAX_CONNECTIONS)
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}/"
        config = uvicorn.Config(app, log_level="error", access_log=False, lifespan="off",
                                timeout_graceful_shutdown=1, backlog=MAX_CONNECTIONS,
                                http=bounded_http({} if counts is None else counts))
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]},
                                       daemon=True, name="view-server")

    def start(self) -> "Server":
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.server.started and self.thread.is_alive() and time.monotonic() < deadline:
            time.sleep(0.01)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=3)
        self.sock.close()


class LiveView:
    """The launcher's side of VIEW=1 / PAUSED=1: the hub, the control pipe's writing end, the server."""

    def __init__(self, parts: Path, room, cfg):
        self.control_r, self.control_w = os.pipe()
        os.set_blocking(self.control_w, False)
        path = parts / "view.sock"         # a name in the abstract namespace if the path is too long
        self.sock_address = str(path) if len(str(path)) < 100 else f"\0limerick-view-{os.getpid()}"
        from wire.config import MISSIONS
        from wire.control import LIVE_WIRES
        from wire.faults import KINDS
        static = {"mode": "live", **room_payload(room, cfg.sensor7), "mission": cfg.mission,
                  "seed": cfg.seed, "limit_s": cfg.limit_s, "ends_itself": MISSIONS[cfg.mission].ends_itself,
                  "live_faults": {w: sorted(KINDS[w]) for w in LIVE_WIRES}}
        self.hub = Hub(self.sock_address, static, self.control_w)
        self.server = Server(make_app(static, self.hub), counts=self.hub.counts).start()
        self.url = self.server.url

    def child_started(self) -> None:
        """The world holds the pipe's reading end now; the launcher keeps only its writing end."""
        os.close(self.control_r)

    def close(self) -> None:
        self.hub.end()
        time.sleep(2 / STREAM_HZ)          # the pages hear that the run ended
        self.server.stop()
        os.close(self.control_w)


# ---------------------------------------------------------------------------------------- CLI
def send_control(run_dir: Path, cmd: dict) -> str:
    try:
        attach = json.loads((run_dir / "attach.json").read_text())
    except (OSError, ValueError):
        raise ViewError(f"{run_dir}: no attach.json (not a live run directory?)") from None
    url = attach.get("control")
    if not url:
        raise ViewError(f"{run_dir}: this run takes no control (started without VIEW=1 or PAUSED=1)")
    req = urllib.request.Request(url, data=json.dumps(cmd).encode(), method="POST",
                                 headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=5) as resp:
            return resp.read().decode()
    except urllib.error.HTTPError as exc:
        raise ViewError(json.loads(exc.read() or b"{}").get("error", str(exc))) from None
    except (urllib.error.URLError, OSError) as exc:
        raise ViewError(f"{url}: the run does not answer ({getattr(exc, 'reason', exc)}); has it ended?") from None


def control_command(words: list[str]) -> dict:
    usage = "control RUN_DIR pause|resume|step [N]|speed K"
    if not words:
        raise ViewError(f"usage: python -m wire.view {usage}")
    what, rest = words[0], words[1:]
    try:
        if what in ("pause", "resume") and not rest:
            return {"cmd": what}
        if what == "step" and len(rest) <= 1:
            return {"cmd": "step", "quanta": int(rest[0]) if rest else 1}
        if what == "speed" and len(rest) == 1:
            return {"cmd": "speed", "speed": float(rest[0])}
    except ValueError:
        pass
    raise ViewError(f"{' '.join(words)[:60]!r}: expected {usage}")


def main(argv=None) -> int:
    from wire.console import survive_closed_output
    survive_closed_output()
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["control"]:
        from wire.config import ConfigError
        try:
            if len(argv) < 3:
                raise ViewError("usage: python -m wire.view control RUN_DIR pause|resume|step [N]|speed K")
            cmd = control_command(argv[2:])
            from wire.control import check_command
            check_command(cmd)
            print(send_control(Path(argv[1]), cmd))
        except (ViewError, ConfigError) as exc:
            print(f"view: {exc}", file=sys.stderr)
            return 2
        return 0
    ap = argparse.ArgumentParser(prog="python -m wire.view", description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", metavar="RUN_DIR", help="a finished run directory (OUT of a run)")
    ap.add_argument("--port", type=int, default=0, help="TCP port on 127.0.0.1 (default: a free one)")
    args = ap.parse_args(argv)
    try:
        static = replay_payload(Path(args.run_dir))
    except ViewError as exc:
        print(f"view: {exc}", file=sys.stderr)
        return 2
    try:
        server = Server(make_app(static))
    except OSError as exc:
        print(f"view: port {args.port}: {exc.strerror}", file=sys.stderr)
        return 2
    server.start()
    print(f"view: {server.url}   (replay of {args.run_dir}; Ctrl-C ends)", flush=True)
    try:
        while server.thread.is_alive():
            server.thread.join(0.5)
    except KeyboardInterrupt:
        pass
    server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
