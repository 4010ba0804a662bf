"""The house's layering, read from the source with ``ast`` (no import runs): data flows one way,
``launch``, ``nodes`` -> ``protocol`` -> ``interface`` -> ``core``, and no module of mdc_ros
imports itself back through others."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'mdc_ros'


def module_name(path):
    parts = path.relative_to(ROOT).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob('*.py'))}


def imports(name):
    """The mdc_ros modules ``name`` imports (a ``from package import x`` counts as importing
    module ``package.x`` when there is one, else ``package``), anywhere in its source."""
    path = MODULES[name]
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')[:len(package.split('.')) - node.level + 1]
                base = '.'.join(anchor + ([node.module] if node.module else []))
            for alias in node.names:
                child = f'{base}.{alias.name}'
                found.add(child if child in MODULES else base)
    return {m for m in found if m in MODULES}


def layer(name):
    parts = name.split('.')
    return parts[1] if len(parts) > 1 else ''


ALLOWED = {
    'core': {'core'},
    'interface': {'interface', 'core'},
    'protocol': {'protocol', 'interface', 'core'},
}
FORBIDDEN = {'nodes': {'launch', 'bench', 'analysis'}}


@pytest.mark.parametrize('name', sorted(MODULES))
def test_imports_point_down_the_layers(name):
    above = {m for m in imports(name) if layer(m) not in ALLOWED.get(layer(name), {layer(m)})}
    above |= {m for m in imports(name) if layer(m) in FORBIDDEN.get(layer(name), ())}
    assert not above, f'{name} imports {sorted(above)} from above its layer'


def test_no_import_cycles():
    graph = {name: imports(name) - {name} for name in MODULES}
    # a package's __init__ re-exports its modules: an import of the package from one of its own
    # modules is not a cycle of the code (``from . import x`` resolves to module x)
    graph = {name: {m for m in targets if not name.startswith(m + '.')}
             for name, targets in graph.items()}
    done, path = set(), []

    def visit(name):
        if name in path:
            raise AssertionError('import cycle: ' + ' -> '.join(path[path.index(name):] + [name]))
        if name in done:
            return
        path.append(name)
        for target in sorted(graph[name]):
            visit(target)
        path.pop()
        done.add(name)

    for name in sorted(graph):
        visit(name)
