"""Print the pinned versions of motionforge[dev] and everything it pulls in (constraints.txt).

Run it in an environment where `pip install -e ".[dev]"` has just resolved, from the repo root:

    python .ci/freeze_constraints.py > constraints.txt

It starts from pyproject.toml's dependencies and ``dev`` extra, walks the installed
distributions' requirements from there and prints ``name==version`` for every one reached,
so the file holds the project's dependency closure and nothing else that happens to be
installed.
"""

from __future__ import annotations

import importlib.metadata as md
import sys
from pathlib import Path

import tomllib
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def project_requirements() -> list[Requirement]:
    project = tomllib.loads(PYPROJECT.read_text())["project"]
    texts = project["dependencies"] + project["optional-dependencies"]["dev"]
    return [Requirement(t) for t in texts]


def closure(roots: list[Requirement]) -> dict[str, str]:
    """Canonical name -> installed version of every distribution ``roots`` pull in."""
    found: dict[str, str] = {}
    todo = [(r.name, frozenset(r.extras)) for r in roots if r.marker is None or r.marker.evaluate()]
    seen: set[tuple[str, frozenset[str]]] = set()
    while todo:
        name, wanted = todo.pop()
        if (name, wanted) in seen:
            continue
        seen.add((name, wanted))
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            sys.exit(f"{name} is required but not installed: pip install -e '.[dev]' first")
        found[canonicalize_name(name)] = dist.version
        for text in dist.requires or []:
            req = Requirement(text)
            envs = [{"extra": e} for e in ("", *wanted)]
            if req.marker is None or any(req.marker.evaluate(env) for env in envs):
                todo.append((req.name, frozenset(req.extras)))
    return found


def main() -> int:
    pins = closure(project_requirements())
    print(
        "# Tested versions of motionforge[dev] and its dependencies (Python "
        f"{sys.version_info.major}.{sys.version_info.minor}, Linux x86_64)."
    )
    print('# Install with: python -m pip install -c constraints.txt -e ".[dev]"')
    print("# Regenerate: python .ci/freeze_constraints.py > constraints.txt (README, Set up).")
    for name in sorted(pins):
        print(f"{name}=={pins[name]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
