"""Standard-library (urllib) file downloader with checksums, retries and atomic replacement.

``download_file`` streams a URL into a temporary file next to ``dest``, hashing it on the fly,
checks the byte count against ``Content-Length`` and the SHA-256 against the expected digest,
fsyncs it and only then moves it into place with ``os.replace``. On any failure the temporary
file is removed and ``dest`` is left exactly as it was, so ``dest`` never holds a partial or
corrupt download.

``is_present`` answers "is a good copy already here?" and caches the (slow) hash of a file in a
sidecar ``<name>.sha256`` JSON file keyed by size and mtime, so repeated checks are cheap.
"""

from __future__ import annotations

import contextlib
import hashlib
import http.client
import json
import os
import re
import tempfile
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from tqdm import tqdm

from moveint.errors import DownloadError

__all__ = ["DownloadResult", "download_file", "is_present", "sha256_of", "sidecar_path"]

_CHUNK = 1 << 16
_USER_AGENT = "moveint-downloader/1 (+urllib)"
_SHA256_RE = re.compile(r"^[0-9a-f]{64}$")
# HTTP statuses worth retrying; every other 4xx/5xx is reported at once.
_RETRY_STATUS = frozenset({408, 425, 429, 500, 502, 503, 504})
_ALLOWED_SCHEMES = ("http://", "https://", "file://")


@dataclass(frozen=True)
class DownloadResult:
    """What ``download_file`` wrote: final path, SHA-256 hex digest and size in bytes."""

    path: Path
    sha256: str
    nbytes: int


class _Transient(Exception):
    """A failure that may go away on retry (connection error, truncated body, HTTP 5xx)."""


class _Fatal(Exception):
    """A failure that retrying will not fix (HTTP 404, bad URL)."""


class _Mismatch(Exception):
    """A complete body whose SHA-256 differs from the expected one."""

    def __init__(self, got: str, nbytes: int) -> None:
        super().__init__(got)
        self.got = got
        self.nbytes = nbytes


def sha256_of(path: Path) -> str:
    """Return the lowercase hex SHA-256 of the file at ``path`` (read in chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sidecar_path(dest: Path) -> Path:
    """Return the path of the hash cache file kept next to ``dest`` (``<name>.sha256``)."""
    dest = Path(dest)
    return dest.with_name(dest.name + ".sha256")


def _normalize_sha(sha256: str | None) -> str | None:
    if sha256 is None:
        return None
    value = sha256.strip().lower()
    if not _SHA256_RE.match(value):
        raise ValueError(f"not a SHA-256 hex digest (64 hex characters): {sha256!r}")
    return value


def _read_sidecar(dest: Path, st: os.stat_result) -> str | None:
    """Return the cached digest of ``dest`` if the sidecar matches its current size and mtime."""
    try:
        data = json.loads(sidecar_path(dest).read_text(encoding="utf-8"))
        if data["size"] == st.st_size and data["mtime_ns"] == st.st_mtime_ns:
            digest = str(data["sha256"])
            return digest if _SHA256_RE.match(digest) else None
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


def _write_sidecar(dest: Path, digest: str) -> None:
    """Record ``digest`` for the current size and mtime of ``dest``; failures are ignored."""
    side = sidecar_path(dest)
    try:
        st = dest.stat()
        payload = json.dumps(
            {"sha256": digest, "size": st.st_size, "mtime_ns": st.st_mtime_ns}, sort_keys=True
        )
        fd, tmp = tempfile.mkstemp(dir=side.parent, prefix=side.name + ".tmp-")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(payload + "\n")
            os.replace(tmp, side)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
    except OSError:
        pass  # read-only data directory and the like: the cache is only an optimisation


def is_present(dest: Path, sha256: str | None, *, cache: bool = True) -> bool:
    """Return True if ``dest`` is a regular file and, when ``sha256`` is given, matches it.

    With ``cache`` the computed digest is stored in ``sidecar_path(dest)`` together with the
    file's size and mtime (ns); later calls reuse it while both are unchanged. (A rewrite that
    keeps size and mtime identical would go unnoticed; ``cache=False`` always re-hashes.)
    """
    dest = Path(dest)
    expected = _normalize_sha(sha256)
    try:
        st = dest.stat()
    except OSError:
        return False
    if not dest.is_file():
        return False
    if expected is None:
        return True
    digest = _read_sidecar(dest, st) if cache else None
    if digest is None:
        try:
            digest = sha256_of(dest)
        except OSError:
            return False
        if cache:
            _write_sidecar(dest, digest)
    return digest == expected


def _fix_hint(url: str, dest: Path, name: str | None) -> str:
    rerun = f"re-run `moveint data download {name}`" if name else "re-run the download"
    return f"Fix: {rerun}, or download the file by hand from {url} and place it at {dest}."


def _content_length(resp: http.client.HTTPResponse) -> int | None:
    raw = resp.headers.get("Content-Length")
    if raw is None:
        return None
    try:
        value = int(raw.strip())
    except ValueError:
        return None
    return value if value >= 0 else None


def _fsync_dir(directory: Path) -> None:
    """Best-effort fsync of a directory so the rename survives a crash (POSIX only)."""
    if os.name != "posix":
        return
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _stream(url: str, fh: BinaryIO, timeout: float, progress: bool, label: str) -> tuple[str, int]:
    """Stream ``url`` into the binary file ``fh``; return (sha256 hex, bytes written)."""
    req = urllib.request.Request(
        url, headers={"User-Agent": _USER_AGENT, "Accept-Encoding": "identity"}
    )
    try:
        resp = urllib.request.urlopen(req, timeout=timeout)  # scheme checked by the caller
    except urllib.error.HTTPError as exc:
        exc.close()
        msg = f"HTTP {exc.code} {exc.reason}"
        if exc.code in _RETRY_STATUS:
            raise _Transient(msg) from exc
        raise _Fatal(msg) from exc
    except urllib.error.URLError as exc:
        raise _Transient(f"cannot connect: {exc.reason}") from exc
    except (OSError, http.client.HTTPException) as exc:
        raise _Transient(f"cannot connect: {exc!r}") from exc

    h = hashlib.sha256()
    nbytes = 0
    with resp:
        expected_len = _content_length(resp)
        with tqdm(
            total=expected_len,
            unit="B",
            unit_scale=True,
            unit_divisor=1024,
            desc=label,
            disable=None if progress else True,  # None: off when stderr is not a terminal
            leave=False,
        ) as bar:
            while True:
                try:
                    chunk = resp.read(_CHUNK)
                except http.client.IncompleteRead as exc:
                    got = nbytes + len(exc.partial)
                    raise _Transient(_short_msg(got, expected_len, "connection dropped")) from exc
                except (OSError, http.client.HTTPException) as exc:
                    raise _Transient(
                        _short_msg(nbytes, expected_len, f"read failed ({exc!r})")
                    ) from exc
                if not chunk:
                    break
                fh.write(chunk)
                h.update(chunk)
                nbytes += len(chunk)
                bar.update(len(chunk))
    if expected_len is not None and nbytes != expected_len:
        raise _Transient(_short_msg(nbytes, expected_len, "truncated body"))
    return h.hexdigest(), nbytes


def _short_msg(got: int, expected: int | None, what: str) -> str:
    if expected is None:
        return f"{what} after {got} bytes"
    return f"{what}: received {got} of {expected} bytes (Content-Length)"


def _attempt(
    url: str, dest: Path, expected: str | None, timeout: float, progress: bool
) -> DownloadResult:
    """One download attempt into a temp file, verified, then atomically moved to ``dest``."""
    fd, tmp_name = tempfile.mkstemp(dir=dest.parent, prefix=dest.name + ".part-")
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            digest, nbytes = _stream(url, fh, timeout, progress, dest.name)
            if expected is not None and digest != expected:
                raise _Mismatch(digest, nbytes)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(dest.parent)
    return DownloadResult(path=dest, sha256=digest, nbytes=nbytes)


def download_file(
    url: str,
    dest: Path,
    sha256: str | None,
    *,
    timeout: float = 60.0,
    retries: int = 2,
    progress: bool = True,
    backoff: float = 0.5,
    name: str | None = None,
) -> DownloadResult:
    """Download ``url`` to ``dest`` atomically and return a ``DownloadResult``.

    ``sha256`` (hex) is verified when given; when None the file is accepted and the computed
    digest is returned in ``result.sha256`` for the caller to report. Transient failures
    (connection errors, truncated bodies, HTTP 408/429/5xx) are retried up to ``retries`` times
    with exponential backoff starting at ``backoff`` seconds; a checksum mismatch on a complete
    body is retried at most once. ``timeout`` is the socket timeout per operation. ``name``
    (a dataset name) only improves the fix suggested in error messages. On success the digest
    is also cached for ``is_present``. Raises ``DownloadError``; ``dest`` is then untouched.
    """
    dest = Path(dest)
    expected = _normalize_sha(sha256)
    if retries < 0:
        raise ValueError(f"retries must be >= 0, got {retries}")
    where = f"Download of {url} to {dest} failed"
    hint = _fix_hint(url, dest, name)
    if not url.lower().startswith(_ALLOWED_SCHEMES):
        raise DownloadError(f"{where}: unsupported URL scheme (use http, https or file). {hint}")
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DownloadError(f"{where}: cannot create directory {dest.parent}: {exc}") from exc

    attempts = retries + 1
    mismatches = 0
    last: Exception | None = None
    detail = ""
    for attempt in range(attempts):
        if attempt:
            time.sleep(backoff * 2 ** (attempt - 1))
        try:
            result = _attempt(url, dest, expected, timeout, progress)
        except _Fatal as exc:
            raise DownloadError(f"{where}: {exc}. Check the URL. {hint}") from exc
        except _Mismatch as exc:
            mismatches += 1
            last = exc
            if mismatches >= 2 or attempt == attempts - 1:
                raise DownloadError(
                    f"{where}: checksum mismatch: expected sha256 {expected}, got {exc.got} "
                    f"({exc.nbytes} bytes received, body complete; {mismatches} attempt(s) "
                    f"gave the wrong file). The upstream file may have changed or a proxy "
                    f"altered it; {dest} was not modified. {hint} If the upstream file changed on "
                    f"purpose, update the expected checksum."
                ) from exc
            continue
        except _Transient as exc:
            last, detail = exc, str(exc)
            continue
        except OSError as exc:  # local problem: temp file, disk full, rename
            raise DownloadError(f"{where}: cannot write in {dest.parent}: {exc}. {hint}") from exc
        _write_sidecar(dest, result.sha256)
        return result
    raise DownloadError(
        f"{where} after {attempts} attempt(s): {detail}; {dest} was not modified. {hint}"
    ) from last
