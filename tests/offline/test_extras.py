"""The report extra (matplotlib) stays off the serving and build paths, and a figure command
without it says which extra to install."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]


def _python(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_serving_and_building_never_import_matplotlib() -> None:
    proc = _python(
        "import sys\n"
        "import service.__main__, service.api.app, offline.build, offline.physics\n"
        "import offline.physics_build, offline.cli\n"
        "offline.cli.build_parser()\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('matplotlib', 'tqdm')))\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout


def test_figure_commands_without_the_report_extra_name_it(tmp_path: Path) -> None:
    # matplotlib made unimportable, as in the serving install (the image)
    proc = _python(
        "import sys\n"
        "sys.modules['matplotlib'] = None\n"
        "from offline.cli import main\n"
        f"url = 'sqlite:///{tmp_path}/store.db'\n"
        f"code = main(['report', '1', '--out', '{tmp_path}/out', '--database-url', url])\n"
        "print('report', code)\n"
        "code = main(['solve', '--height', '0.03', '--width', '0.05', '--plot',"
        f" '{tmp_path}/g.png'])\n"
        "print('solve', code)\n"
        "from offline.extras import MissingExtra\n"
        "from offline.physics import render_grasp\n"
        "try:\n"
        "    render_grasp(None, None)\n"
        "except MissingExtra as exc:\n"
        "    print('render', exc)\n"
    )
    assert proc.returncode == 0, proc.stderr
    assert "report 2" in proc.stdout and "solve 2" in proc.stdout, proc.stdout
    assert "render render_grasp needs matplotlib" in proc.stdout, proc.stdout
    for command in ("python -m offline report", "python -m offline solve --plot"):
        assert f"{command} needs matplotlib" in proc.stderr, proc.stderr
    assert proc.stderr.count("pip install 'grasp-service[report]'") == 2, proc.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "g.png").exists()
