"""Type-check the package as it installs: thermalsim/ with protocols/, services/ and deploy/
inside it (pyproject.toml's package-dir). mypy cannot follow setuptools' editable finder, so
this lays the package out as a tree of symbolic links in a temporary folder and runs mypy
there (options in pyproject.toml [tool.mypy]); paths in messages are mapped back.

    python tools/typecheck.py            # exit code of mypy; run by .ci/run
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MAPPED = {"protocols": "protocols", "services": "services", "deploy": "deploy"}


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        pkg = Path(tmp) / "thermalsim"
        pkg.mkdir()
        for entry in (REPO / "thermalsim").iterdir():
            if entry.name not in MAPPED and entry.name != "__pycache__":
                os.symlink(entry, pkg / entry.name)
        for sub, folder in MAPPED.items():
            os.symlink(REPO / folder, pkg / sub)
        proc = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(REPO / "pyproject.toml"),
                               "-p", "thermalsim"], cwd=tmp, capture_output=True, text=True)
        out = proc.stdout + proc.stderr
        for sub, folder in MAPPED.items():
            out = out.replace(f"thermalsim/{sub}/", f"{folder}/")
        print(out, end="")
        return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
