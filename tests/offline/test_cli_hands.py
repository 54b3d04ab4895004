"""``python -m offline hand import|export|list``: a checked pair is stored, anything else is one
line naming the file and element, exit 2, and nothing stored; export gives the texts back."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from offline.cli import main
from service.core.hand.model import available_hands, shipped_file
from service.store import db, repository
from service.store.hands import shipped_hand_files

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = "allegro_right"
NAME = "test_hand"


@pytest.fixture
def url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'grasp.db'}"


@pytest.fixture
def pair(tmp_path: Path) -> tuple[Path, Path]:
    """A test hand: the shipped Allegro's URDF and mapping, the mapping renamed."""
    files = shipped_hand_files(SHIPPED)
    folder = tmp_path / "hand"
    folder.mkdir()
    urdf = folder / files.urdf_file
    urdf.write_text(files.urdf)
    mapping = folder / "test.mapping.json"
    mapping.write_text(files.mapping.replace(f'"name": "{SHIPPED}"', f'"name": "{NAME}"', 1))
    assert json.loads(mapping.read_text())["name"] == NAME
    return urdf, mapping


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def stored(url: str) -> list[str]:
    db.upgrade_to_head(url)  # a refused import may not even have opened the store
    engine = db.make_engine(url)
    try:
        with db.make_session_factory(engine)() as session:
            return repository.stored_hand_names(session)
    finally:
        engine.dispose()


def test_import_stores_the_hand(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    code, out, err = run(capsys, "hand", "import", str(urdf), "--mapping", str(mapping),
                         "--database-url", url)  # fmt: skip
    assert code == 0, err
    assert f"imported hand '{NAME}'" in out
    assert stored(url) == sorted([*available_hands(), NAME])  # the shipped ones too
    model = repository.load_stored_hand(url, NAME)
    assert model.name == NAME and len(model.actuated_joint_names) == 16
    code, out, _ = run(capsys, "hand", "import", str(urdf), "--mapping", str(mapping),
                       "--database-url", url)  # fmt: skip
    assert code == 0 and "nothing changed" in out
    code, out, _ = run(capsys, "hand", "list", "--database-url", url)
    assert code == 0
    line = next(line for line in out.splitlines() if line.startswith(NAME))
    assert "imported" in line and "no table set" in line
    assert next(line for line in out.splitlines() if line.startswith(SHIPPED)).split()[1] == (
        "shipped"
    )


def test_import_under_another_name(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    urdf, mapping = pair
    code, _, err = run(capsys, "hand", "import", str(urdf), "--mapping", str(mapping),
                       "--name", "renamed_hand", "--database-url", url)  # fmt: skip
    assert code == 0, err
    assert repository.load_stored_hand(url, "renamed_hand").name == "renamed_hand"
    assert NAME not in stored(url)
    code, _, _ = run(capsys, "hand", "export", "renamed_hand", "--out", str(tmp_path / "out"),
                     "--database-url", url)  # fmt: skip
    exported = json.loads((tmp_path / "out" / "renamed_hand.mapping.json").read_text())
    assert code == 0 and exported["name"] == "renamed_hand"


def _bad_import(
    capsys: pytest.CaptureFixture[str], url: str, urdf: Path, mapping: Path, *more: str
) -> str:
    code, out, err = run(capsys, "hand", "import", str(urdf), "--mapping", str(mapping),
                         "--database-url", url, *more)  # fmt: skip
    assert code == 2, (out, err)
    assert out == "" and err.startswith("error: ") and err.count("\n") == 1, err
    assert NAME not in stored(url)
    return err


def test_a_joint_the_urdf_lacks_is_refused_naming_file_and_element(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    data = json.loads(mapping.read_text())
    wrong = data["fingers"][0]["joints"][1]["name"]
    data["fingers"][0]["joints"][1]["name"] = "no_such_joint"
    bad = mapping.with_name("bad.mapping.json")
    bad.write_text(json.dumps(data))
    err = _bad_import(capsys, url, urdf, bad)
    assert "bad.mapping.json" in err and "no_such_joint" in err and wrong not in err


def test_a_broken_urdf_is_refused_naming_it(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    urdf.write_text(urdf.read_text()[:500])  # cut off mid-element
    assert urdf.name in _bad_import(capsys, url, urdf, mapping)


def test_a_missing_file_is_refused_naming_it(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    missing = urdf.with_name("nowhere.urdf")
    assert f"{missing}: no such file" in _bad_import(capsys, url, missing, mapping)


def test_a_thumb_that_cannot_oppose_is_refused(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    # the thumb's base joint held near its lowest angle: it never turns to face the fingers
    text = urdf.read_text()
    assert text.count('lower="0.263" upper="1.396"') == 1
    urdf.write_text(text.replace('lower="0.263" upper="1.396"', 'lower="0.263" upper="0.30"'))
    err = _bad_import(capsys, url, urdf, mapping)
    assert f"{mapping.name}: hand '{NAME}': the thumb cannot oppose the middle finger" in err


def test_kinematics_the_solver_cannot_use_are_refused(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    # the middle finger's second flexion axis turned off its first's: not a planar finger
    text = urdf.read_text()
    start = text.index('<joint name="joint_6.0"')
    end = text.index("</joint>", start)
    joint = text[start:end]
    assert 'xyz="0 1 0"' in joint.replace("0.0", "0")
    bent = joint.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0.8 0.6"/>')
    assert bent != joint, joint
    urdf.write_text(text[:start] + bent + text[end:])
    err = _bad_import(capsys, url, urdf, mapping)
    assert f"{mapping.name}: " in err and "finger 'middle'" in err and "not parallel" in err


def test_a_shipped_name_or_a_bad_name_is_refused(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    urdf, mapping = pair
    err = _bad_import(capsys, url, urdf, mapping, "--name", SHIPPED)
    assert f"hand name '{SHIPPED}' belongs to a hand shipped" in err
    assert repository.load_stored_hand(url, SHIPPED).name == SHIPPED  # untouched
    assert "--name" in _bad_import(capsys, url, urdf, mapping, "--name", "no spaces")


def test_export_round_trips_the_texts(
    url: str, pair: tuple[Path, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    urdf, mapping = pair
    assert run(capsys, "hand", "import", str(urdf), "--mapping", str(mapping),
               "--database-url", url)[0] == 0  # fmt: skip
    out = tmp_path / "exported"
    code, printed, err = run(capsys, "hand", "export", NAME, "--out", str(out),
                             "--database-url", url)  # fmt: skip
    assert code == 0, err
    assert (out / urdf.name).read_text() == urdf.read_text()
    assert (out / f"{NAME}.mapping.json").read_text() == mapping.read_text()
    assert printed.split() == [str(out / urdf.name), str(out / f"{NAME}.mapping.json")]
    # and the exported pair imports again as the same hand
    code, printed, _ = run(capsys, "hand", "import", str(out / urdf.name), "--mapping",
                           str(out / f"{NAME}.mapping.json"), "--database-url", url)  # fmt: skip
    assert code == 0 and "nothing changed" in printed


def test_export_of_a_shipped_hand_gives_the_package_files(
    url: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    for name in available_hands():
        code, _, err = run(capsys, "hand", "export", name, "--out", str(tmp_path),
                           "--database-url", url)  # fmt: skip
        assert code == 0, err
        files = shipped_hand_files(name)
        assert (tmp_path / files.urdf_file).read_text() == shipped_file(name, files.urdf_file)
        assert (tmp_path / f"{name}.mapping.json").read_text() == files.mapping


def test_export_of_an_unknown_hand(url: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "hand", "export", "nobody", "--database-url", url)
    assert code == 2 and "unknown hand 'nobody'; stored hands: " in err


def test_build_of_an_unknown_hand_is_a_clear_error(url: str) -> None:
    # A process of its own: the build command sets up the process's logging.
    env = {**os.environ, "GRASP_DATABASE_URL": url, "GRASP_LOG_FORMAT": "plain"}
    done = subprocess.run(
        [sys.executable, "-m", "offline", "build", "--hand", "nobody"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert "unknown hand 'nobody'; stored hands: " in done.stderr and SHIPPED in done.stderr
