"""pyproject's explicit package list covers every package folder (one thermalsim namespace)."""
from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    mapping = cfg["package-dir"]
    found = set()
    for pkg, folder in mapping.items():
        base = ROOT / folder
        for init in base.rglob("__init__.py"):
            rel = init.parent.relative_to(base)
            name = ".".join([pkg, *rel.parts]) if rel.parts else pkg
            if any(name.startswith(other + ".") or name == other for other in mapping if other != pkg and
                   other.startswith(pkg + ".")):
                continue   # belongs to a more specific mapping
            found.add(name)
    assert found <= listed, f"add to pyproject [tool.setuptools] packages: {sorted(found - listed)}"
    assert listed <= found | {"thermalsim"}, f"listed but missing: {sorted(listed - found)}"


def test_a_campaign_worker_does_not_import_matplotlib() -> None:
    """A campaign worker writes kpis.json only: importing the runner and the KPI document must
    not pull in matplotlib (about half a second per worker process; issue 9)."""
    import subprocess
    import sys

    code = ("import sys, thermalsim.campaign.runner\n"
            "from thermalsim.analysis.report import kpis_document\n"
            "import thermalsim.analysis\n"
            "assert 'matplotlib' not in sys.modules, 'matplotlib imported'\n"
            "from thermalsim.analysis import plot_run\n"
            "assert 'matplotlib' in sys.modules and callable(plot_run)\n")
    subprocess.run([sys.executable, "-c", code], check=True)
