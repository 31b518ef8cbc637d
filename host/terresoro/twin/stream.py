"""The twin's camera on the network: an MJPEG stream over HTTP, as many IP cameras serve it.

``GET /`` (or ``/stream.mjpg``): ``multipart/x-mixed-replace`` JPEG parts, the newest frame each
time one is published (a slow client skips frames, as with a real camera). ``GET /frame.jpg``: the
newest frame once. Other paths are handed to ``handlers`` (the twin's truth and controls), which
return ``(status, content_type, body_bytes)``. Bound to 127.0.0.1 only.
"""
from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qs, urlparse

BOUNDARY = "terresoroframe"


class FrameBoard:
    """The newest JPEG and its number; ``wait_newer(n)`` blocks until a frame after n exists."""

    def __init__(self):
        self._cond = threading.Condition()
        self.jpeg: bytes | None = None
        self.number = 0
        self.closed = False

    def publish(self, jpeg: bytes) -> None:
        with self._cond:
            self.jpeg = jpeg
            self.number += 1
            self._cond.notify_all()

    def wait_newer(self, number: int, timeout: float = 2.0):
        with self._cond:
            self._cond.wait_for(lambda: self.number > number or self.closed, timeout)
            return self.number, self.jpeg

    def close(self):
        with self._cond:
            self.closed = True
            self._cond.notify_all()


class MjpegServer:
    """``start() -> url``; ``stop()``. ``port=0`` picks a free port."""

    def __init__(self, board: FrameBoard, port: int = 0, handlers: dict | None = None):
        self.board = board
        self.handlers = dict(handlers or {})
        outer = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.0"

            def log_message(self, *args):      # quiet: the twin prints its own lines
                pass

            def do_GET(self):
                url = urlparse(self.path)
                try:
                    if url.path in ("/", "/stream.mjpg"):
                        self._stream()
                    elif url.path == "/frame.jpg":
                        _, jpeg = outer.board.wait_newer(0)
                        self._reply(200, "image/jpeg", jpeg or b"")
                    elif url.path in outer.handlers:
                        query = {k: v[-1] for k, v in parse_qs(url.query).items()}
                        self._reply(*outer.handlers[url.path](query))
                    else:
                        self._reply(404, "text/plain", b"not found\n")
                except (BrokenPipeError, ConnectionResetError):
                    pass                        # the client went away

            def _reply(self, status, ctype, body):
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def _stream(self):
                self.send_response(200)
                self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
                self.send_header("Cache-Control", "no-cache")
                self.end_headers()
                seen = 0
                while not outer.board.closed:
                    n, jpeg = outer.board.wait_newer(seen)
                    if n == seen or jpeg is None:
                        continue
                    seen = n
                    self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                     f"Content-Length: {len(jpeg)}\r\n\r\n".encode())
                    self.wfile.write(jpeg)
                    self.wfile.write(b"\r\n")
                    self.wfile.flush()

        self.httpd = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self.httpd.daemon_threads = True
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="twin-http",
                                        daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.httpd.server_address[1]}/"

    def start(self) -> str:
        self._thread.start()
        return self.url

    def stop(self) -> None:
        self.board.close()
        self.httpd.shutdown()
        self.httpd.server_close()
