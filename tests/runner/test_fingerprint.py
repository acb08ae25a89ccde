"""The code fingerprint follows every import statement of the project, imports nothing, and
ignores comments and docstrings."""

from __future__ import annotations

import sys
from pathlib import Path

from runner.fingerprint import CodeFingerprinter

PKG = {
    "__init__.py": '"""pkg."""\n',
    "stage.py": (
        '"""A stage module."""\nimport json\n\n\ndef run():\n'
        "    from mypkg.heavy import solve  # imported lazily, still part of the code\n"
        "    from mypkg import helpers\n    return solve(), helpers\n"
    ),
    "heavy.py": "import mypkg_missing_dependency  # never imported by the fingerprint\n\n\ndef solve():\n    return 1\n",
    "helpers.py": "X = 1\n",
    "unused.py": "Y = 2\n",
}


def make_pkg(root: Path) -> Path:
    pkg = root / "mypkg"
    pkg.mkdir()
    for name, text in PKG.items():
        (pkg / name).write_text(text)
    return pkg


def test_closure_follows_lazy_and_submodule_imports_without_importing(
    tmp_path: Path, monkeypatch
) -> None:
    pkg = make_pkg(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    fp = CodeFingerprinter().fingerprint(pkg / "stage.py", "mypkg.stage", [pkg])
    assert sorted(fp) == [
        "mypkg/__init__.py",
        "mypkg/heavy.py",
        "mypkg/helpers.py",
        "mypkg/stage.py",
    ]
    assert "mypkg.heavy" not in sys.modules and "mypkg" not in sys.modules


def test_comments_and_docstrings_do_not_count_code_does(tmp_path: Path, monkeypatch) -> None:
    pkg = make_pkg(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    before = CodeFingerprinter().fingerprint(pkg / "stage.py", "mypkg.stage", [pkg])
    helpers = pkg / "helpers.py"
    helpers.write_text('"""Now documented."""\n# a comment\nX = 1  # same value\n')
    assert CodeFingerprinter().fingerprint(pkg / "stage.py", "mypkg.stage", [pkg]) == before
    helpers.write_text("X = 2\n")
    after = CodeFingerprinter().fingerprint(pkg / "stage.py", "mypkg.stage", [pkg])
    assert after["mypkg/helpers.py"] != before["mypkg/helpers.py"]
    assert after["mypkg/stage.py"] == before["mypkg/stage.py"]


def test_builtin_retarget_stage_covers_the_robot_model() -> None:
    import stages.retarget.stage as stage

    root = Path(stage.__file__).resolve().parents[1]
    fp = CodeFingerprinter().fingerprint(Path(stage.__file__), stage.__name__, [root])
    assert {
        "stages/robot/model.py",
        "stages/retarget/solver/banded.py",
        "stages/motion/quat.py",
    } <= set(fp)
    assert not any(k.startswith("runner/") for k in fp)  # the engine is not part of stage code
