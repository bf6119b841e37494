"""The dependency rule of the layout: plant_sim -> link, autopilot -> link, never across.

Only the launchers (auv-hil and the comparison study) may see the simulator, and only the
public modules listed for each below; the controllers, the control loop and the telemetry never do.
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
# The plant_sim modules each launcher may import: what it imports today. A new one must be added
# here on purpose, so reaching into the simulator's internals (dynamics, integrator) shows up.
LAUNCHERS: dict[str, set[str]] = {
    "autopilot/launch/hil.py": {"plant_sim.config", "plant_sim.vehicle"},  # options, Mode
    "autopilot/launch/study.py": {"plant_sim.config"},  # the plant's options, the rudder limit
    "autopilot/launch/cosim.py": {"plant_sim.config", "plant_sim.plant", "plant_sim.vehicle"},
    "autopilot/launch/batch.py": {"plant_sim.batch", "plant_sim.config"},  # the batched study
}


def _is_module(dotted: str) -> bool:
    """Whether `dotted` names a module or package of this repository."""
    base = REPO.joinpath(*dotted.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imported_modules(path: Path) -> set[str]:
    """Full dotted names of the absolute imports anywhere in the file, function bodies included.

    `from pkg import name` counts as pkg.name when that is a module of the repository (as in
    `from plant_sim import cli`), else as pkg, so a submodule cannot hide behind its package.
    """
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                names.add(sub if _is_module(sub) else node.module)
    return names


def imported_packages(path: Path) -> set[str]:
    return {name.split(".")[0] for name in imported_modules(path)}


def modules(package: str) -> list[Path]:
    return sorted((REPO / package).rglob("*.py"))


def simulator_modules(path: Path) -> set[str]:
    return {name for name in imported_modules(path) if name.split(".")[0] == "plant_sim"}


@pytest.mark.parametrize("path", modules("link"), ids=str)
def test_link_depends_on_neither_side(path):
    assert not imported_packages(path) & {"plant_sim", "autopilot"}


@pytest.mark.parametrize("path", modules("plant_sim"), ids=str)
def test_plant_never_imports_the_autopilot(path):
    assert "autopilot" not in imported_packages(path)


@pytest.mark.parametrize("path", modules("autopilot"), ids=str)
def test_autopilot_never_imports_the_simulator(path):
    allowed = LAUNCHERS.get(str(path.relative_to(REPO)), set())
    assert simulator_modules(path) <= allowed


@pytest.mark.parametrize("launcher", sorted(LAUNCHERS))
def test_launcher_exemptions_are_current(launcher):
    # An exemption for a file that was moved, or no longer needs the simulator, must go: else it
    # would silently let that path (or a new file there) import plant_sim.
    path = REPO / launcher
    assert path.is_file()
    assert simulator_modules(path) == LAUNCHERS[launcher]
    assert all(_is_module(name) for name in LAUNCHERS[launcher])


def test_imports_are_read_in_full_inside_functions(tmp_path):
    # The reader itself, on a known answer: nested and aliased imports, a submodule imported
    # from its package, a name imported from a module, and a relative import (not counted).
    source = tmp_path / "sample.py"
    source.write_text(
        "import os.path as osp\n"
        "from plant_sim import cli as sim_cli\n"
        "from . import sibling\n"
        "def f():\n"
        "    from plant_sim.params import Drift\n"
        "    import plant_sim.vehicle\n"
    )
    assert imported_modules(source) == {"os.path", "plant_sim.cli", "plant_sim.params", "plant_sim.vehicle"}


COMMANDS = {"plant_sim.cli", "autopilot.cli", "autopilot.launch.hil", "autopilot.launch.study"}


def test_no_command_module_is_imported_as_a_library():
    # A command's parser and main are its own: another command composes the configuration
    # types (plant_sim.config, autopilot.config), it does not borrow a command's functions.
    for package in ("link", "plant_sim", "autopilot"):
        for path in modules(package):
            if path.name != "__main__.py":  # `python -m package` runs the package's command
                assert not imported_modules(path) & COMMANDS, path
    for name in COMMANDS:
        assert _is_module(name)
