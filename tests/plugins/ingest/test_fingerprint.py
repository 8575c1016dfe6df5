"""ingest stages rerun when the files behind their `path` change (cache key fingerprint)."""

from __future__ import annotations

import os

from plugins.ingest.files import fingerprint_paths


def test_fingerprint_changes_with_new_or_edited_files(tmp_path):
    (tmp_path / "a.csv").write_text("t,v\n0,1\n")
    first = fingerprint_paths(str(tmp_path), "*.csv")
    assert fingerprint_paths(str(tmp_path), "*.csv") == first
    (tmp_path / "b.csv").write_text("t,v\n0,2\n")
    second = fingerprint_paths(str(tmp_path), "*.csv")
    assert second != first
    st = (tmp_path / "a.csv").stat()
    os.utime(tmp_path / "a.csv", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert fingerprint_paths(str(tmp_path), "*.csv") != second
    assert fingerprint_paths(None, "*.csv") == ""
