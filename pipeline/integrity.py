"""Content hashes of cache entries: what a manifest records, and the check of an entry against it.

Every file of an entry (tables and the files stages wrote) is listed in its
manifest with its size and a content hash, and the manifest carries a digest
of itself, so a flipped byte, a truncation, a removed or added file and a
hand-edited manifest are all detected. The hash is XXH3-128 (``xxhash``):
``bench/bench_cache.py`` measured it at a few percent of the time to write a
1 GB entry, where ``hashlib``'s blake2b and sha256 cost about as much as the
write itself. It is not a cryptographic hash and need not be: whoever can
write to the cache can rewrite a manifest too, so hashes detect damage
(disks, copies, shared filesystems, edits), not tampering; docs/security.md
says what follows. A manifest names its algorithm, so a verifier reads
entries hashed with any algorithm of :data:`ALGORITHMS`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import xxhash

ALGORITHM = "xxh3_128"  # what new entries are hashed with (chosen by bench/bench_cache.py)
ALGORITHMS: dict[str, Callable[[], Any]] = {
    "xxh3_128": xxhash.xxh3_128,
    "blake2b": hashlib.blake2b,
    "sha256": hashlib.sha256,
}
MANIFEST = "manifest.json"
NO_HASHES = "records no content hashes (written before they existed, or edited)"
_CHUNK = 1 << 20


def file_hash(path: Path, algorithm: str = ALGORITHM) -> str:
    """``"<algorithm>:<hex digest>"`` of the bytes of ``path``, read in 1 MiB chunks."""
    h = ALGORITHMS[algorithm]()
    buf = bytearray(_CHUNK)
    view = memoryview(buf)
    with open(path, "rb", buffering=0) as fh:
        while n := fh.readinto(buf):
            h.update(view[:n])
    return f"{algorithm}:{h.hexdigest()}"


def hash_folder(folder: Path, algorithm: str = ALGORITHM) -> dict[str, dict[str, Any]]:
    """Every file under ``folder`` but the manifest: relative POSIX path -> ``{"size", "hash"}``."""
    listing: dict[str, dict[str, Any]] = {}
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path != folder / MANIFEST:
            rel = path.relative_to(folder).as_posix()
            listing[rel] = {"size": path.stat().st_size, "hash": file_hash(path, algorithm)}
    return listing


def manifest_digest(manifest: Mapping[str, Any], algorithm: str = ALGORITHM) -> str:
    """The digest of a manifest's canonical JSON, its own ``digest`` field left out."""
    body = {k: v for k, v in manifest.items() if k != "digest"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), default=str)
    h = ALGORITHMS[algorithm]()
    h.update(text.encode())
    return f"{algorithm}:{h.hexdigest()}"


def seal(manifest: Mapping[str, Any], folder: Path) -> dict[str, Any]:
    """The manifest with the listing of ``folder``'s files and its own digest added.

    The result is what ``json.loads`` of its JSON gives back (non-JSON values
    turned into strings first), so the digest checks out when read again.
    """
    sealed = json.loads(json.dumps({**manifest, "content": hash_folder(folder)}, default=str))
    sealed["digest"] = manifest_digest(sealed)
    return sealed


def check(folder: Path, manifest: Mapping[str, Any] | None = None, *,
          only: Callable[[str], bool] | None = None) -> list[tuple[str, str]]:
    """The damage of the entry in ``folder``: ``(file, problem)`` pairs, empty when intact.

    ``manifest`` is the parsed ``manifest.json`` (read here when None).
    ``only`` restricts the check of file contents to the paths it accepts
    (the manifest's digest and the listing are always checked).
    """
    if manifest is None:
        try:
            manifest = json.loads((folder / MANIFEST).read_text())
        except (OSError, ValueError) as exc:
            return [(MANIFEST, f"unreadable ({exc.__class__.__name__}: {exc})")]
    if not isinstance(manifest, Mapping):
        return [(MANIFEST, "is not a JSON object")]
    digest = manifest.get("digest")
    listing = manifest.get("content")
    if digest is None and listing is None:
        return [(MANIFEST, NO_HASHES)]
    if not isinstance(digest, str) or not isinstance(listing, Mapping):
        return [(MANIFEST, "its digest or its listing of files is missing or malformed (edited)")]
    algorithm = digest.partition(":")[0]
    if algorithm not in ALGORITHMS:
        return [(MANIFEST, f"names an unknown hash algorithm {algorithm!r}")]
    if manifest_digest(manifest, algorithm) != digest:
        return [(MANIFEST, "its digest does not match its content (edited or damaged)")]
    problems = [(rel, p) for rel, rec in sorted(listing.items())
                if (only is None or only(rel)) and (p := _check_file(folder / rel, rec))]
    problems += [(rel, "is not listed in the manifest (added after the entry was written)")
                 for rel in _present(folder) if rel not in listing]
    return problems


def _check_file(path: Path, record: Any) -> str | None:
    if not isinstance(record, Mapping) or not isinstance(record.get("hash"), str):
        return "has no hash in the manifest"
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return "is missing"
    except OSError as exc:
        return f"cannot be read ({exc})"
    if size != record.get("size"):
        return f"has {size} bytes, the manifest says {record.get('size')} (truncated or extended)"
    algorithm = record["hash"].partition(":")[0]
    if algorithm not in ALGORITHMS:
        return f"has a hash of unknown algorithm {algorithm!r}"
    try:
        actual = file_hash(path, algorithm)
    except OSError as exc:
        return f"cannot be read ({exc})"
    return None if actual == record["hash"] else "content hash differs from the manifest (damaged)"


def _present(folder: Path) -> list[str]:
    out = []
    for root, _dirs, names in os.walk(folder):
        for name in names:
            rel = Path(root, name).relative_to(folder).as_posix()
            if rel != MANIFEST:
                out.append(rel)
    return sorted(out)
