"""`hstv-hil bus serve` behind its guard (canbus/serve.py): what a web page or a stranger on
the network could do to python-can-remote's own server is refused, over real sockets."""

from __future__ import annotations

import base64
import http.client
import os
import subprocess
from urllib.parse import urlparse

import can
import pytest

from tests.canbus.test_remote import EXE, serve, stop


@pytest.fixture(scope="module")
def server_url():  # type: ignore[no-untyped-def]
    server, url = serve()
    try:
        yield server, url
    finally:
        stop(server)


def _get(url: str, path: str, websocket: bool, origin: str | None = None) -> int:
    o = urlparse(url)
    conn = http.client.HTTPConnection(o.netloc, timeout=10)
    headers = {}
    if websocket:
        headers = {
            "Upgrade": "websocket",
            "Connection": "Upgrade",
            "Sec-WebSocket-Key": base64.b64encode(os.urandom(16)).decode(),
            "Sec-WebSocket-Version": "13",
            "Sec-WebSocket-Protocol": "can.json.v1",
        }
    if origin is not None:
        headers["Origin"] = origin
    conn.request("GET", path, headers=headers)
    status = conn.getresponse().status
    conn.close()
    return status


def test_no_file_is_served(server_url) -> None:  # type: ignore[no-untyped-def]
    _, url = server_url
    token_path = urlparse(url).path
    for path in ("/", "/index.html", "/" + "../" * 12 + "etc/passwd", token_path):
        assert _get(url, path, websocket=False) == 404, path


def test_a_websocket_needs_the_token_and_no_foreign_origin(server_url) -> None:  # type: ignore[no-untyped-def]
    _, url = server_url
    token_path = urlparse(url).path
    assert _get(url, "/", websocket=True) == 403
    assert _get(url, "/" + "x" * 22 + "/", websocket=True) == 403
    assert _get(url, token_path, websocket=True, origin="https://evil.example") == 403
    # the right token from a tool (no Origin) is upgraded; a bus then works through it
    with (
        can.Bus(interface="remote", channel=url) as a,
        can.Bus(interface="remote", channel=url) as b,
    ):
        a.send(can.Message(arbitration_id=0x123, data=bytes([1, 2]), is_extended_id=False))
        msg = b.recv(10.0)
        assert msg is not None and msg.arbitration_id == 0x123


def test_the_guard_logs_every_connection() -> None:
    server, url = serve()
    try:
        _get(url, "/", websocket=True)
        with can.Bus(interface="remote", channel=url):
            pass
    finally:
        stop(server)
    assert server.stderr is not None
    log = server.stderr.read().decode()
    assert "refused 127.0.0.1: wrong or missing token" in log
    assert "connection from 127.0.0.1" in log


@pytest.mark.parametrize("host", ["0.0.0.0", "", "192.0.2.1"])
def test_a_host_off_loopback_is_refused_without_insecure_listen(host: str) -> None:
    res = subprocess.run(
        [EXE, "bus", "serve", "--host", host, "--seconds", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 2
    assert "--insecure-listen" in res.stderr and "Traceback" not in res.stderr


def test_tls_serves_the_guarded_endpoint(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """--cert/--key: the same guard behind wss:// (a self-signed certificate, made here)."""
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            *("openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1"),
            *("-subj", "/CN=127.0.0.1", "-keyout", str(key), "-out", str(cert)),
        ],
        check=True,
        capture_output=True,
    )
    server, url = serve("--cert", str(cert), "--key", str(key))
    try:
        assert url.startswith("wss://127.0.0.1:")
        with (
            can.Bus(interface="remote", channel=url) as a,
            can.Bus(interface="remote", channel=url) as b,
        ):
            a.send(can.Message(arbitration_id=0x7, data=bytes([3]), is_extended_id=False))
            msg = b.recv(10.0)
            assert msg is not None and msg.arbitration_id == 0x7
    finally:
        stop(server)
