"""The HTTP API over a real socket, on the built 20-pair simulated session."""

from __future__ import annotations

import http.client
import json
import threading
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from dcdp_capture.annotate.server import make_server
from dcdp_capture.errors import SessionError
from dcdp_capture.imageio import read_image


def _get(url: str):
    with urllib.request.urlopen(url, timeout=20) as r:
        return r.status, dict(r.headers), r.read()


def _send(url: str, body: bytes, method: str, token: str | None):
    headers = {"X-Dcdp-Token": token} if token else {}
    req = urllib.request.Request(url, data=body, method=method, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=20) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read())


def test_page_list_layers_and_mask_round_trip(built20, serve):
    with serve(built20) as srv:
        status, headers, page = _get(srv.url)
        assert status == 200 and srv.token.encode() in page and b"/static/app.js" in page
        for asset in ("", "static/app.js", "static/app.css"):  # nothing is fetched from any other host
            assert b"http" not in _get(srv.url + asset)[2].replace(b"HTTP", b"")
        listing = json.loads(_get(srv.url + "api/pairs")[2])
        assert len(listing["pairs"]) == 20 and listing["counts"]["unseen"] == 20
        assert all(p["built"] for p in listing["pairs"])
        info = json.loads(_get(srv.url + "api/pairs/0007")[2])
        g = info["grid"]
        assert (g["full_w"], g["full_h"], g["k"], g["w"], g["h"]) == (320, 240, 2, 160, 120)
        assert set(info["layers"]) == {"rgb", "dp_left", "dp_right", "disparity", "confidence", "disparity_conf"}
        assert 0 < info["valid_pct"] <= 100
        for layer in info["layers"]:
            _, headers, data = _get(srv.url + f"api/pairs/0007/layer/{layer}")
            img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
            assert headers["Content-Type"] == ("image/jpeg" if layer in ("rgb", "dp_left", "dp_right") else "image/png")
            assert img.shape[:2] == (120, 160) and img.ndim == (2 if layer.startswith("dp") else 3)
        disp = cv2.imdecode(np.frombuffer(_get(srv.url + "api/pairs/0007/layer/disparity")[2], np.uint8), cv2.IMREAD_UNCHANGED)
        shown = (disp[..., 3] > 0).mean() * 100  # alpha marks the ground truth kept
        inner = (320 - 2 * 40) * (240 - 2 * 40) / (320 * 240)  # the sample covers the image less the 40 px crop
        assert abs(shown - info["valid_pct"] * inner) < 1.5, (shown, info["valid_pct"] * inner)

        _, headers, raw = _get(srv.url + "api/pairs/0007/mask")
        assert headers["X-Mask-Etag"] == "none" and len(raw) == 160 * 120 and not any(raw)
        work = np.zeros((120, 160), np.uint8)
        work[10:20, 30:50] = 1
        code, saved = _send(srv.url + "api/pairs/0007/mask?base=none", work.tobytes(), "PUT", srv.token)
        assert code == 200 and saved["status"] == "masked" and saved["changed_blocks"] == 200
        full = read_image(built20.mask_path("0007"))
        assert full.shape == (240, 320) and np.array_equal(full > 0, np.kron(work, np.ones((2, 2), np.uint8)) > 0)
        code, err = _send(srv.url + "api/pairs/0007/mask?base=none", work.tobytes(), "PUT", srv.token)
        assert code == 409 and err["etag"] == saved["etag"] and "another tab" in err["error"]
        _, headers, raw = _get(srv.url + "api/pairs/0007/mask")
        assert headers["X-Mask-Etag"] == saved["etag"] and np.array_equal(np.frombuffer(raw, np.uint8).reshape(120, 160), work)
        code, rev = _send(srv.url + "api/pairs/0008/review", b'{"decision": "reject"}', "POST", srv.token)
        assert code == 200 and rev["status"] == "rejected"

    with serve(built20) as srv:  # a new server (re-opening) shows the saved state
        listing = json.loads(_get(srv.url + "api/pairs")[2])
        st = {p["pair_id"]: p["status"] for p in listing["pairs"]}
        assert st["0007"] == "masked" and st["0008"] == "rejected" and listing["counts"]["unseen"] == 18
        assert json.loads(_get(srv.url + "api/pairs/0008")[2])["review"]["status"] == "rejected"


def test_bad_requests_get_one_clear_message(built20, serve):
    with serve(built20) as srv:
        body = bytes(160 * 120)
        assert _send(srv.url + "api/pairs/0001/mask?base=none", body, "PUT", None)[0] == 403  # no token
        assert _send(srv.url + "api/pairs/0001/mask?base=none", body, "PUT", "guess")[0] == 403
        code, err = _send(srv.url + "api/pairs/0001/mask?base=none", body[:-1], "PUT", srv.token)
        assert code == 400 and "160x120" in err["error"]
        code, err = _send(srv.url + "api/pairs/0042/review", b'{"decision": "accept"}', "POST", srv.token)
        assert code == 400 and "no complete scene pair 0042" in err["error"]
        code, err = _send(srv.url + "api/pairs/0001/review", b"not json", "POST", srv.token)
        assert code == 400 and "JSON" in err["error"]
        with pytest.raises(urllib.error.HTTPError) as e:
            _get(srv.url + "api/pairs/0001/layer/depth")
        assert e.value.code == 404
        host, port = srv.server_address[:2]
        conn = http.client.HTTPConnection(host, port, timeout=10)
        conn.request("GET", "/api/pairs", headers={"Host": f"evil.example:{port}"})  # DNS rebinding
        assert conn.getresponse().status == 403
        conn.close()
        assert not built20.mask_path("0001").exists()


def test_parallel_requests_from_two_tabs(built20, serve):
    """Two tabs hammering saves and reads of one mask: every read is a whole mask, none is lost."""
    with serve(built20) as srv:
        results: list[int] = []

        def tab(n: int) -> None:
            for _ in range(40):
                _, headers, raw = _get(srv.url + "api/pairs/0002/mask")
                work = np.frombuffer(raw, np.uint8).reshape(120, 160).copy()
                work[n * 40 + len(results) % 30, :] = 1
                code, _ = _send(srv.url + f"api/pairs/0002/mask?base={headers['X-Mask-Etag']}", work.tobytes(), "PUT", srv.token)
                results.append(code)
                if code == 200:
                    return

        threads = [threading.Thread(target=tab, args=(n,)) for n in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(60)
        assert results.count(200) == 2 and set(results) <= {200, 409}
        full = read_image(built20.mask_path("0002")) > 0
        rows = np.nonzero(full.any(axis=1))[0] // 2
        assert (rows < 30).any() and (rows >= 40).any()  # both tabs' rows are in the file


def test_server_refuses_a_session_without_pairs_and_a_busy_port(built20, tmp_path, serve):
    from dcdp_capture.session import Session

    empty = Session.create(tmp_path / "empty", built20.config)
    with pytest.raises(SessionError, match="no complete scene pairs"):
        make_server(empty, port=0)
    with serve(built20) as srv:
        with pytest.raises(SessionError, match="choose another --port"):
            make_server(built20, port=srv.server_address[1])


def test_writes_need_a_sound_content_length(built20, serve):
    """A negative or missing Content-Length is refused before any body is read (no unbounded read)."""
    with serve(built20) as srv:
        host, port = srv.server_address[:2]
        for length, status in (("-1", 400), ("abc", 400), (None, 411)):
            conn = http.client.HTTPConnection(host, port, timeout=10)
            conn.putrequest("PUT", "/api/pairs/0001/mask")
            conn.putheader("X-Dcdp-Token", srv.token)
            if length is not None:
                conn.putheader("Content-Length", length)
            conn.endheaders()
            assert conn.getresponse().status == status
            conn.close()
        assert not built20.mask_path("0001").exists()
