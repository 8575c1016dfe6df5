"""Run ``pipe`` in a subprocess that obeys file permissions, as root too.

Root ignores ``chmod`` (the capabilities ``CAP_DAC_OVERRIDE`` and ``CAP_DAC_READ_SEARCH``), so a
test of a ``chmod 000`` folder or a read-only cache means nothing when the suite runs as root,
as it does in CI. Switching to user nobody fails where the interpreter lives under ``/root``; so
the subprocess stays root and drops those capabilities instead (``setpriv``, from util-linux),
which makes the kernel check permission bits for it as for any user.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

CAPS = "-dac_override,-dac_read_search,-fowner"
REPO = Path(__file__).resolve().parents[2]


def prefix() -> list[str]:
    """The command prefix that drops the permission-bypassing capabilities ([] for a user who has none)."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv (util-linux): cannot drop CAP_DAC_OVERRIDE")
    probe = subprocess.run([setpriv, f"--inh-caps={CAPS}", f"--bounding-set={CAPS}", "true"],
                           capture_output=True, text=True)
    if probe.returncode != 0:  # no CAP_SETPCAP in this container
        pytest.skip(f"setpriv cannot drop capabilities here: {probe.stderr.strip()}")
    return [setpriv, f"--inh-caps={CAPS}", f"--bounding-set={CAPS}"]


def pipe(*args: str | Path, cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m pipeline ARGS`` as a process that permission bits apply to."""
    cmd = [*prefix(), sys.executable, "-m", "pipeline", *map(str, args)]
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH")) if p)  # the code under test
    return subprocess.run(cmd, cwd=cwd, env={**os.environ, "PYTHONPATH": path, **(env or {})},
                          capture_output=True, text=True, timeout=180)


def restore(root: Path) -> None:
    """Make every folder and file under ``root`` writable again, so that the test's cleanup can remove it."""
    for path in [root, *root.rglob("*")]:
        if not path.is_symlink():
            os.chmod(path, 0o755 if path.is_dir() else 0o644)
