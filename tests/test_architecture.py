"""The dependency rule of the layout: plant_sim -> link, autopilot -> link, never across.

Only the launchers (auv-hil and the comparison study) may see the simulator; the
controllers, the control loop and the telemetry never do.
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LAUNCHERS = {"autopilot/hil.py", "autopilot/study.py"}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def modules(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


@pytest.mark.parametrize("path", modules("link"), ids=str)
def test_link_depends_on_neither_side(path):
    assert not imported_packages(path) & {"plant_sim", "autopilot"}


@pytest.mark.parametrize("path", modules("plant_sim"), ids=str)
def test_plant_never_imports_the_autopilot(path):
    assert "autopilot" not in imported_packages(path)


@pytest.mark.parametrize("path", modules("autopilot"), ids=str)
def test_autopilot_never_imports_the_simulator(path):
    if str(path.relative_to(REPO)) in LAUNCHERS:
        return
    assert "plant_sim" not in imported_packages(path)
