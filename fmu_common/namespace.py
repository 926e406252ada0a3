"""Each FMU runs its own Python: the packages an FMU carries, under a top-level package of its own.

pythonfmu imports an FMU's Python through the process's one `sys.modules`, by the plain names
of the modules in its resources/. Two FMUs that carry a package of the same name (both carry
`fmu_common`) would run whichever copy was imported first, and so would two builds of one FMU.
The build therefore stages what an FMU carries under one package named after its slave script
and a fresh build id:

    resources/heartlander_plant_<id>/__init__.py
    resources/heartlander_plant_<id>/fmu_common/...      the run-time kit
    resources/heartlander_plant_<id>/plant_fmu/...       the model package
    resources/heartlander_plant_<id>_slave.py            the slave script (resources/slavemodule.txt)

and rewrites the absolute imports between the packages it carries
(`from fmu_common.slave import X` becomes `from heartlander_plant_<id>.fmu_common.slave import X`);
relative imports stay as they are. The sources keep their plain names: the rewrite is the
build's, on its copy. A plain `import fmu_common` would bind another name once rewritten, so
the carried packages use from-imports only (`rewrite` refuses one).
"""
from __future__ import annotations

import ast
import shutil
import uuid
from collections.abc import Iterable
from pathlib import Path

SLAVE_SUFFIX = "_slave"  # the slave script's module is the namespace's name and this


def namespace_name(script: Path) -> str:
    """A top-level package name for one build of the FMU of `script`: its stem and a fresh id."""
    return f"{script.stem}_{uuid.uuid4().hex[:12]}"


def rewrite(source: str, packages: Iterable[str], namespace: str, origin: str = "<source>") -> str:
    """`source` with its absolute from-imports of `packages` moved under `namespace`; ValueError
    naming the line for a plain `import` of one of them."""
    packages = set(packages)
    lines = source.splitlines(keepends=True)
    for node in ast.walk(ast.parse(source, origin)):
        if isinstance(node, ast.Import) and any(a.name.split(".")[0] in packages for a in node.names):
            raise ValueError(f"{origin}:{node.lineno}: a plain import of a carried package; use a from-import")
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module.split(".")[0] in packages:
            line = lines[node.lineno - 1]
            start = line.index(node.module, node.col_offset)
            lines[node.lineno - 1] = f"{line[:start]}{namespace}.{line[start:]}"
    return "".join(lines)


def stage(script: Path, packages: Iterable[Path], folder: Path) -> Path:
    """Copy the slave `script` and the `packages` it imports into `folder`, under one fresh
    namespace package; the staged script's path (`folder`/<namespace>_slave.py), beside the
    package `folder`/<namespace>."""
    packages = [Path(p) for p in packages]
    namespace = namespace_name(script)
    root = folder / namespace
    root.mkdir(parents=True)
    (root / "__init__.py").write_text(f'"""The Python of one build of the FMU of {script.name} '
                                      '(fmu_common/namespace.py)."""\n')
    left_out = {"__pycache__", script.name}
    for package in packages:
        shutil.copytree(package, root / package.name, ignore=lambda _, names: [n for n in names if n in left_out])
    names = [p.name for p in packages]
    for module in root.rglob("*.py"):
        module.write_text(rewrite(module.read_text(), names, namespace, str(module.relative_to(folder))))
    staged = folder / f"{namespace}{SLAVE_SUFFIX}.py"
    staged.write_text(rewrite(script.read_text(), names, namespace, script.name))
    return staged


def carried_module(names: Iterable[str], module: str) -> str:
    """The name an FMU imports its copy of `module` (dotted, e.g. 'fmu_common.life_cycle') by,
    from the FMU's file names: under its namespace, or plain in an FMU built without one."""
    tail = "/" + module.replace(".", "/") + ".py"
    for name in names:
        if name.startswith("resources/") and name.endswith(tail):
            return name[len("resources/"):-len(".py")].replace("/", ".")
    raise LookupError(f"the FMU carries no {module}")
