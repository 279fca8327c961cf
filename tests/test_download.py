"""Tests of moveint.datasets.download against a real HTTP server on 127.0.0.1.

The server serves the real data directory ($MOVEINT_DATA_DIR, else <repo>/../shared/data);
files are only ever downloaded into pytest's tmp_path. URL prefixes select the behaviour:
/ok/ serves the file, /drop/ sends Content-Length then closes halfway, /chunkdrop/ stops a
chunked body halfway, /dropfirst/ and /503first/ fail on the first request of a path only.
"""

from __future__ import annotations

import hashlib
import http.server
import os
import sys
import threading
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

try:
    import moveint.datasets.download  # noqa: F401
except ImportError:  # not installed: use the source tree
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from moveint.datasets.download import (  # noqa: E402
    DownloadResult,
    download_file,
    is_present,
    sha256_of,
    sidecar_path,
)
from moveint.errors import DownloadError  # noqa: E402

pytestmark = pytest.mark.realdata

NUISI = "nuisi/traj_data.npz"
NUISI_SHA = "ffc98d4b7006a02fc65791573d8a684cf0e80fa95032bfdd525dfdbf26a3a19b"
BUETEPAGE = "buetepage_hr/traj_data.npz"
BUETEPAGE_SHA = "08adeecdcae6ea83b141f4c1bd2c00bf980457d0688581e67611e70839fe2c80"
WRONG_SHA = "0" * 64
FAST = {"timeout": 5.0, "backoff": 0.01, "progress": False}


def _data_dir() -> Path:
    env = os.environ.get("MOVEINT_DATA_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="module")
def data_dir() -> Path:
    d = _data_dir()
    missing = [rel for rel in (NUISI, BUETEPAGE) if not (d / rel).is_file()]
    if missing:
        msg = f"data files {missing} not found in {d} (set MOVEINT_DATA_DIR)"
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return d


class _Handler(http.server.BaseHTTPRequestHandler):
    """Serves files of ``root`` with the misbehaviour selected by the first path segment."""

    root: Path
    hits: Counter[str]
    lock: threading.Lock
    timeout = 5  # socket timeout of the handler: no request can hang the server

    def log_message(self, format: str, *args: object) -> None:
        pass

    def _file(self, rel: str) -> bytes | None:
        root = self.root.resolve()
        path = (root / rel).resolve()
        if root not in path.parents or not path.is_file():
            return None
        return path.read_bytes()

    def do_GET(self) -> None:
        mode, _, rel = self.path.lstrip("/").partition("/")
        with self.lock:
            self.hits[self.path] += 1
            first = self.hits[self.path] == 1
        body = self._file(rel)
        if body is None or mode not in {"ok", "drop", "chunkdrop", "dropfirst", "503first"}:
            self.send_error(404, "Not Found")
            return
        if mode == "503first" and first:
            self.send_error(503, "Service Unavailable")
            return
        if mode == "chunkdrop":
            self.protocol_version = "HTTP/1.1"
            self.send_response(200)
            self.send_header("Transfer-Encoding", "chunked")
            self.send_header("Connection", "close")
            self.end_headers()
            half = body[: len(body) // 2]
            self.wfile.write(b"%x\r\n" % len(body) + half)  # announce full chunk, send half
            self.wfile.flush()
            self.close_connection = True
            return
        self.send_response(200)
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if mode == "drop" or (mode == "dropfirst" and first):
            self.wfile.write(body[: len(body) // 2])  # then HTTP/1.0 closes the connection
        else:
            self.wfile.write(body)


@dataclass
class Server:
    base: str
    hits: Counter[str]

    def url(self, mode: str, rel: str) -> str:
        return f"{self.base}/{mode}/{rel}"


@pytest.fixture(scope="module")
def server(data_dir: Path) -> Iterator[Server]:
    hits: Counter[str] = Counter()
    handler = type("H", (_Handler,), {"root": data_dir, "hits": hits, "lock": threading.Lock()})
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    httpd.daemon_threads = True
    thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.05})
    thread.daemon = True
    thread.start()
    try:
        host, port = httpd.server_address[:2]
        yield Server(base=f"http://{host}:{port}", hits=hits)
    finally:
        httpd.shutdown()
        httpd.server_close()
        thread.join(timeout=5)


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".part-" in p.name or ".tmp-" in p.name)


def test_download_with_checksum(server: Server, data_dir: Path, tmp_path: Path) -> None:
    dest = tmp_path / "sub" / "traj_data.npz"
    res = download_file(server.url("ok", NUISI), dest, NUISI_SHA, **FAST)
    assert isinstance(res, DownloadResult)
    assert res.path == dest and res.sha256 == NUISI_SHA
    assert res.nbytes == (data_dir / NUISI).stat().st_size
    assert dest.read_bytes() == (data_dir / NUISI).read_bytes()
    assert sha256_of(dest) == NUISI_SHA
    assert _leftovers(dest.parent) == []


def test_download_without_checksum_reports_digest(server: Server, tmp_path: Path) -> None:
    dest = tmp_path / "b.npz"
    res = download_file(server.url("ok", BUETEPAGE), dest, None, **FAST)
    assert res.sha256 == BUETEPAGE_SHA == sha256_of(dest)
    assert is_present(dest, BUETEPAGE_SHA)


def test_checksum_mismatch(server: Server, tmp_path: Path) -> None:
    dest = tmp_path / "traj_data.npz"
    url = server.url("ok", NUISI)
    before = server.hits[f"/ok/{NUISI}"]
    with pytest.raises(DownloadError) as ei:
        download_file(url, dest, WRONG_SHA, retries=5, name="nuisi", **FAST)
    msg = str(ei.value)
    assert WRONG_SHA in msg and NUISI_SHA in msg
    assert url in msg and str(dest) in msg and "moveint data download nuisi" in msg
    assert server.hits[f"/ok/{NUISI}"] - before == 2  # retried once, not 5 times
    assert not dest.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("mode", ["drop", "chunkdrop"])
def test_dropped_connection(server: Server, data_dir: Path, tmp_path: Path, mode: str) -> None:
    dest = tmp_path / "traj_data.npz"
    url = server.url(mode, NUISI)
    before = server.hits[f"/{mode}/{NUISI}"]
    with pytest.raises(DownloadError) as ei:
        download_file(url, dest, NUISI_SHA, retries=2, **FAST)
    msg = str(ei.value)
    assert url in msg and str(dest) in msg and "3 attempt" in msg
    if mode == "drop":
        size = (data_dir / NUISI).stat().st_size
        assert f"received {size // 2} of {size} bytes" in msg
    assert server.hits[f"/{mode}/{NUISI}"] - before == 3
    assert not dest.exists()
    assert list(tmp_path.iterdir()) == []


def test_truncated_without_checksum_still_detected(server: Server, tmp_path: Path) -> None:
    dest = tmp_path / "traj_data.npz"
    with pytest.raises(DownloadError, match="Content-Length"):
        download_file(server.url("drop", NUISI), dest, None, retries=0, **FAST)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("mode", ["dropfirst", "503first"])
def test_retry_after_one_failure(server: Server, tmp_path: Path, mode: str) -> None:
    dest = tmp_path / "traj_data.npz"
    res = download_file(server.url(mode, BUETEPAGE), dest, BUETEPAGE_SHA, retries=2, **FAST)
    assert res.sha256 == BUETEPAGE_SHA == sha256_of(dest)
    assert server.hits[f"/{mode}/{BUETEPAGE}"] == 2
    assert _leftovers(tmp_path) == []


def test_no_retry_left_fails(server: Server, tmp_path: Path) -> None:
    dest = tmp_path / "traj_data.npz"
    with pytest.raises(DownloadError, match="503"):
        download_file(server.url("503first", NUISI), dest, NUISI_SHA, retries=0, **FAST)
    assert list(tmp_path.iterdir()) == []


def test_existing_good_dest_survives_failed_redownload(server: Server, tmp_path: Path) -> None:
    dest = tmp_path / "traj_data.npz"
    download_file(server.url("ok", NUISI), dest, NUISI_SHA, **FAST)
    stat_before = dest.stat()
    with pytest.raises(DownloadError):
        download_file(server.url("drop", NUISI), dest, NUISI_SHA, retries=1, **FAST)
    with pytest.raises(DownloadError):
        download_file(server.url("ok", BUETEPAGE), dest, NUISI_SHA, **FAST)  # wrong file
    with pytest.raises(DownloadError):
        download_file(server.url("ok", "missing.npz"), dest, NUISI_SHA, **FAST)
    assert sha256_of(dest) == NUISI_SHA
    assert dest.stat().st_mtime_ns == stat_before.st_mtime_ns
    assert is_present(dest, NUISI_SHA)
    assert _leftovers(tmp_path) == []


def test_404_names_url(server: Server, tmp_path: Path) -> None:
    dest = tmp_path / "x.npz"
    url = server.url("ok", "no/such/file.npz")
    with pytest.raises(DownloadError) as ei:
        download_file(url, dest, None, retries=3, **FAST)
    msg = str(ei.value)
    assert url in msg and "404" in msg and str(dest) in msg
    assert server.hits["/ok/no/such/file.npz"] == 1  # a 404 is not retried
    assert list(tmp_path.iterdir()) == []


def test_connection_refused(tmp_path: Path) -> None:
    import socket

    with socket.socket() as s:  # a port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    url = f"http://127.0.0.1:{port}/x.npz"
    with pytest.raises(DownloadError, match="cannot connect") as ei:
        download_file(url, tmp_path / "x.npz", None, retries=1, **FAST)
    assert url in str(ei.value)
    assert list(tmp_path.iterdir()) == []


def test_is_present(server: Server, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import moveint.datasets.download as dl

    dest = tmp_path / "traj_data.npz"
    assert not is_present(dest, NUISI_SHA)
    assert not is_present(dest, None)
    assert not is_present(tmp_path, None)  # a directory is not a file

    download_file(server.url("ok", NUISI), dest, NUISI_SHA, **FAST)
    assert is_present(dest, NUISI_SHA)
    assert is_present(dest, NUISI_SHA.upper())
    assert is_present(dest, None)
    assert not is_present(dest, BUETEPAGE_SHA)
    assert sidecar_path(dest).is_file()

    def boom(path: Path) -> str:
        raise AssertionError("sidecar cache not used")

    with monkeypatch.context() as m:  # cached: no re-hash while size and mtime are unchanged
        m.setattr(dl, "sha256_of", boom)
        assert is_present(dest, NUISI_SHA)

    # Corrupt one byte in place, same size; force a different mtime so the cache is invalid.
    st = dest.stat()
    data = bytearray(dest.read_bytes())
    data[len(data) // 2] ^= 0xFF
    dest.write_bytes(bytes(data))
    os.utime(dest, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    assert not is_present(dest, NUISI_SHA)
    assert not is_present(dest, NUISI_SHA, cache=False)
    assert is_present(dest, hashlib.sha256(bytes(data)).hexdigest())

    # A garbage sidecar is ignored, not trusted.
    sidecar_path(dest).write_text("not json", encoding="utf-8")
    assert not is_present(dest, NUISI_SHA)


def test_bad_sha_argument(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        is_present(tmp_path / "x", "abc")
    with pytest.raises(ValueError):
        download_file("http://127.0.0.1:1/x", tmp_path / "x", "xyz", **FAST)


def test_cli_download_then_load(server: Server, tmp_path: Path, capsys, monkeypatch) -> None:
    """`moveint data download` stores the file where `load` finds it; a bad file never lands."""
    from moveint.cli import main
    from moveint.datasets import load

    monkeypatch.delenv("MOVEINT_DATA_DIR", raising=False)
    dest = tmp_path / "data"
    wrong = server.url("ok", BUETEPAGE)  # another file under nuisi's name -> checksum mismatch
    assert main(["data", "download", "nuisi-pepper", "--data-dir", str(dest), "--url", wrong]) == 2
    assert "sha256" in capsys.readouterr().err
    assert not (dest / NUISI).exists() and _leftovers(dest / "nuisi") == []
    url = server.url("ok", NUISI)
    assert main(["data", "download", "nuisi-pepper", "--data-dir", str(dest), "--url", url]) == 0
    assert NUISI_SHA in capsys.readouterr().out
    assert len(load("nuisi-pepper", "test", dest)) == 11
    assert main(["data", "download", "nuisi-hhi", "--data-dir", str(dest), "--url", url]) == 0
    assert "already present" in capsys.readouterr().out  # the same file serves both names
    assert main(["data", "list", "--data-dir", str(dest)]) == 0
    listing = capsys.readouterr().out
    assert any(line.startswith("nuisi-pepper") and " yes " in line for line in listing.splitlines())
    assert any(line.startswith("buetepage-yumi") and " no " in line for line in listing.splitlines())


def test_changed_file_warns_until_download_restores_it(server: Server, data_dir: Path, tmp_path: Path,
                                                       capsys, monkeypatch) -> None:
    """The fix the load warning names (`moveint data download NAME`) replaces a changed file;
    the restored file then loads silently and is recorded with the published sha256."""
    import warnings

    import numpy as np

    from moveint.cli import main
    from moveint.datasets import data_record, load
    from moveint.datasets.safe_npz import load_npz

    monkeypatch.delenv("MOVEINT_DATA_DIR", raising=False)
    dest = tmp_path / "data"
    arrays = load_npz(data_dir / NUISI)
    shifted = np.empty(len(arrays["test_data"]), dtype=object)
    shifted[:] = [x + 0.05 for x in arrays["test_data"]]  # every test trajectory moved by 5 cm
    (dest / "nuisi").mkdir(parents=True)
    np.savez_compressed(dest / NUISI, **{**arrays, "test_data": shifted})
    changed = sha256_of(dest / NUISI)
    with pytest.warns(UserWarning, match=f"sha256 {changed}, but .* has sha256 {NUISI_SHA}"):
        ds = load("nuisi-pepper", "test", dest)
    assert data_record(ds.info)["sha256"] == changed and len(ds) == 11
    url = server.url("ok", NUISI)
    assert main(["data", "download", "nuisi-pepper", "--data-dir", str(dest), "--url", url]) == 0
    assert NUISI_SHA in capsys.readouterr().out
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = load("nuisi-pepper", "test", dest)
    assert data_record(ds.info)["sha256"] == NUISI_SHA
