"""An MJPEG stream over HTTP (multipart/x-mixed-replace), on 127.0.0.1, from the standard library.

GET /stream sends every published JPEG as one part of a multipart/x-mixed-replace response (what
IP cameras serve and what `cv2.VideoCapture` opens with its FFmpeg backend); GET /snapshot.jpg
sends the newest JPEG once. Faults switch at run time:

- "frozen": every new part repeats the frame that was current when the fault began;
- "lost": open streams are closed and new requests get 503 Service Unavailable;
- "stalled": connections stay open, but nothing more is sent.
"""

from __future__ import annotations

import socket
import threading
from collections import Counter
from enum import StrEnum
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class StreamFault(StrEnum):
    """Faults of the camera stream."""

    NONE = "none"
    FROZEN = "frozen"
    LOST = "lost"
    STALLED = "stalled"
    RESIZED = "resized"  # frames at half the camera model's size (perception must reject them)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    owner: MjpegServer


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    server_version = "robotd-camera-twin/1"

    def log_message(self, format: str, *args: Any) -> None:  # quiet: counters tell the story
        return

    def do_GET(self) -> None:
        owner = self.server.owner
        path = self.path.split("?", 1)[0]
        if owner.fault is StreamFault.LOST:
            owner.count("refused_lost")
            self.send_error(503, "camera stream lost (fault injection)")
            return
        if path == owner.path:
            self._stream(owner)
        elif path == "/snapshot.jpg":
            frame, _ = owner.current()
            if frame is None:
                self.send_error(503, "no frame yet")
                return
            self.send_response(200)
            self.send_header("Content-Type", "image/jpeg")
            self.send_header("Content-Length", str(len(frame)))
            self.end_headers()
            self.wfile.write(frame)
        else:
            self.send_error(404, f"try {owner.path} or /snapshot.jpg")

    def _stream(self, owner: MjpegServer) -> None:
        self.request.settimeout(owner.send_timeout)
        self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)  # no Nagle wait on a part's tail
        self.send_response(200)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={owner.boundary}")
        self.send_header("Cache-Control", "no-cache, no-store")
        self.send_header("Pragma", "no-cache")
        self.send_header("Connection", "close")
        self.end_headers()
        owner.count("streams_opened")
        last_seq = -1
        try:
            while True:
                frame, seq = owner.wait_newer(last_seq, timeout=0.25)
                if owner.stopping or owner.fault is StreamFault.LOST:
                    owner.count("streams_closed_by_fault" if not owner.stopping else "streams_closed_on_stop")
                    return
                if frame is None or seq == last_seq or owner.fault is StreamFault.STALLED:
                    last_seq = seq if owner.fault is StreamFault.STALLED else last_seq
                    continue
                last_seq = seq
                head = (
                    f"--{owner.boundary}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(frame)}\r\n\r\n"
                ).encode("ascii")
                self.wfile.write(head + frame + b"\r\n")
                self.wfile.flush()
                owner.count("parts_sent")
        except (TimeoutError, BrokenPipeError, ConnectionResetError, OSError):
            owner.count("streams_dropped_by_client")


class MjpegServer:
    """Serves published JPEG frames; host must be a loopback address in tests (127.0.0.1)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0, path: str = "/stream",
                 boundary: str = "frame", send_timeout: float = 2.0) -> None:
        self.host, self.requested_port, self.path, self.boundary = host, port, path, boundary
        self.send_timeout = send_timeout
        self.fault = StreamFault.NONE
        self.stopping = False
        self.counters: Counter[str] = Counter()
        self._cond = threading.Condition()
        self._frame: bytes | None = None
        self._frozen: bytes | None = None
        self._seq = 0
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Bind and serve in a background thread (idempotent)."""
        with self._lock:
            if self._server is not None:
                return
            self.stopping = False
            server = _Server((self.host, self.requested_port), _Handler)
            server.owner = self
            self._server = server
            self._thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1},
                                            name="mjpeg-server", daemon=True)
            self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Close every stream and the listening socket (idempotent)."""
        with self._lock:
            server, thread = self._server, self._thread
            self._server, self._thread = None, None
        if server is None:
            return
        self.stopping = True
        with self._cond:
            self._cond.notify_all()
        server.shutdown()
        server.server_close()
        if thread is not None:
            thread.join(timeout)

    @property
    def port(self) -> int:
        """The bound port (the OS picks one when constructed with port 0)."""
        if self._server is None:
            raise RuntimeError("MjpegServer is not started")
        return int(self._server.server_address[1])

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}{self.path}"

    # --- frames and faults -------------------------------------------------------------------
    def publish(self, jpeg: bytes) -> None:
        """Make `jpeg` the newest frame and wake the streams."""
        with self._cond:
            self._frame = bytes(jpeg)
            self._seq += 1
            self._cond.notify_all()

    def set_fault(self, fault: StreamFault | str) -> None:
        """Switch the stream's fault ("none", "frozen", "lost", "stalled")."""
        f = StreamFault(fault)
        with self._cond:
            if f is StreamFault.FROZEN and self.fault is not StreamFault.FROZEN:
                self._frozen = self._frame
            self.fault = f
            self.counters[f"fault_{f.value}"] += 1
            self._cond.notify_all()

    def current(self) -> tuple[bytes | None, int]:
        """(frame as served, sequence number)."""
        with self._cond:
            return self._served(), self._seq

    def wait_newer(self, seq: int, timeout: float) -> tuple[bytes | None, int]:
        """Block until a frame newer than `seq` is published (or timeout); return it and its seq."""
        with self._cond:
            if self._seq == seq and not self.stopping:
                self._cond.wait(timeout)
            return self._served(), self._seq

    def _served(self) -> bytes | None:
        if self.fault is StreamFault.FROZEN and self._frozen is not None:
            return self._frozen
        return self._frame

    def count(self, key: str) -> None:
        with self._cond:
            self.counters[key] += 1
