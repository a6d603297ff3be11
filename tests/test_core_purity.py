"""The core (app.motion, app.style) must not pull in web or database libraries, and must not
write files: reading and writing folders is the adapters' work (app.folders, app.cli,
app.services)."""

import ast
import pkgutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import app
import app.motion
import app.style

FORBIDDEN = ("fastapi", "sqlalchemy", "pydantic", "starlette", "worker")

#: Method or function names that write, move or delete files whatever they are called on.
WRITING_CALLS = {
    "write_text", "write_bytes", "mkdir", "makedirs", "touch", "unlink", "rmdir", "rmtree",
    "symlink_to", "hardlink_to", "tofile", "savetxt",
}  # fmt: skip
#: Names that write only as functions of ``os`` (``list.remove`` and ``str.replace`` do not).
OS_CALLS = {"remove", "rename", "replace", "truncate", "link", "symlink"}
#: Calls that write to their argument ``index``: allowed only into an in-memory buffer.
SINKS = {"save": 0, "savez": 0, "savez_compressed": 0, "savefig": 0, "dump": 1, "imwrite": 0}
#: Modules whose only purpose here would be files on disk.
FILE_MODULES = ("shutil", "tempfile")
BUFFERS = ("BytesIO", "StringIO")


def _core_modules() -> list[str]:
    names = []
    for pkg in (app.motion, app.style):
        names.append(pkg.__name__)
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            names.append(info.name)
    return names


def _core_files() -> list[Path]:
    return sorted(
        p for pkg in (app.motion, app.style) for root in pkg.__path__
        for p in Path(root).rglob("*.py")
    )  # fmt: skip


def _name(func: ast.expr) -> str:
    if isinstance(func, ast.Attribute):
        return func.attr
    return func.id if isinstance(func, ast.Name) else ""


def _buffers(scope: ast.AST) -> set[str]:
    """Names bound to ``io.BytesIO()`` / ``io.StringIO()`` in a function (or module)."""
    out = set()
    for node in ast.walk(scope):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call):
            if _name(node.value.func) in BUFFERS:
                out |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return out


def _open_mode(call: ast.Call) -> ast.expr | None:
    """The mode argument of ``open(path, mode)`` or ``path.open(mode)``, if any."""
    for kw in call.keywords:
        if kw.arg == "mode":
            return kw.value
    at = 0 if isinstance(call.func, ast.Attribute) and _name(call.func) == "open" else 1
    if isinstance(call.func, ast.Attribute) and isinstance(call.func.value, ast.Name):
        if call.func.value.id in ("io", "os", "builtins", "codecs"):
            at = 1  # io.open(path, mode): the path comes first
    return call.args[at] if len(call.args) > at else None


def file_writes(source: str, filename: str = "<core>") -> list[str]:
    """Every place in ``source`` that writes to the file system, as ``file:line: what``."""
    tree = ast.parse(source, filename)
    found = []
    scopes = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
    enclosing = {}
    for scope in [tree, *scopes]:  # innermost function wins: visited last
        for node in ast.walk(scope):
            enclosing[node] = scope
    for node in ast.walk(tree):
        where = f"{filename}:{getattr(node, 'lineno', 0)}"
        if isinstance(node, ast.Import | ast.ImportFrom):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
            for m in mods:
                if (m or "").split(".")[0] in FILE_MODULES:
                    found.append(f"{where}: imports {m}")
        if not isinstance(node, ast.Call):
            continue
        name = _name(node.func)
        on_os = isinstance(node.func, ast.Attribute) and isinstance(node.func.value, ast.Name) \
            and node.func.value.id == "os"
        if name in WRITING_CALLS or (on_os and name in OS_CALLS):
            found.append(f"{where}: {name}()")
        elif name == "open":
            mode = _open_mode(node)
            if mode is not None and not (
                isinstance(mode, ast.Constant) and isinstance(mode.value, str)
                and not set(mode.value) & set("wax+")
            ):
                found.append(f"{where}: open() for writing ({ast.unparse(mode)})")
        elif name in SINKS:
            at = SINKS[name]
            target = node.args[at] if len(node.args) > at else None
            safe = _buffers(enclosing[node])
            if not (isinstance(target, ast.Name) and target.id in safe):
                what = ast.unparse(target) if target is not None else "?"
                found.append(f"{where}: {name}() into {what}, not an in-memory buffer")
    return found


def test_core_imports_no_web_or_db_code():
    modules = _core_modules()
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\n"
        "print(','.join(sorted(bad)))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"core imported: {out.stdout.strip()}"


def test_core_writes_no_files():
    files = _core_files()
    assert len(files) > 30  # both packages, subpackages included
    repo = Path(app.__file__).resolve().parent.parent
    found = [w for p in files for w in file_writes(p.read_text(), str(p.relative_to(repo)))]
    assert found == [], "the core writes files:\n" + "\n".join(found)


WRITES = {
    "Path.write_text": "def f(root, m):\n    (root / 'x.bvh').write_text(dumps(m))\n",
    "Path.write_bytes": "def f(p, b):\n    p.write_bytes(b)\n",
    "Path.mkdir": "def f(p):\n    p.parent.mkdir(parents=True, exist_ok=True)\n",
    "append": "def f(path, text):\n    with path.open('a', encoding='utf-8') as fh:\n"
              "        fh.write(text)\n",
    "open w": "def f(name):\n    with open(name, 'w') as fh:\n        fh.write('x')\n",
    "open mode kw": "def f(name):\n    open(name, mode='wb')\n",
    "open unknown mode": "def f(name, mode):\n    open(name, mode)\n",
    "io.open": "import io\ndef f(name):\n    io.open(name, 'x')\n",
    "np.save": "import numpy as np\ndef f(a):\n    np.save('a.npy', a)\n",
    "np.savez": "import numpy as np\ndef f(a, path):\n    np.savez_compressed(path, a=a)\n",
    "savetxt": "import numpy as np\ndef f(a):\n    np.savetxt('a.txt', a)\n",
    "tofile": "def f(a):\n    a.tofile('a.bin')\n",
    "joblib.dump to a path": "import joblib\ndef f(m):\n    joblib.dump(m, 'm.joblib')\n",
    "savefig to a path": "def f(fig, out):\n    fig.savefig(out, format='png')\n",
    "os.remove": "import os\ndef f(p):\n    os.remove(p)\n",
    "os.replace": "import os\ndef f(a, b):\n    os.replace(a, b)\n",
    "shutil": "import shutil\n",
    "tempfile": "from tempfile import TemporaryDirectory\n",
}


@pytest.mark.parametrize("case", list(WRITES))
def test_the_write_check_catches_a_write(case):
    assert file_writes(textwrap.dedent(WRITES[case])), case


def test_the_write_check_lets_reads_and_buffers_pass():
    source = textwrap.dedent("""
        import io
        import joblib
        def f(path, fig, payload):
            text = path.read_text()
            with open(path) as fh, open(path, "rb") as fb, path.open("r") as fr:
                pass
            buf = io.BytesIO()
            joblib.dump(payload, buf, compress=3)
            out = io.BytesIO()
            fig.savefig(out, format="png")
            [1, 2].remove(1)
            return text.replace("a", "b")
    """)
    assert file_writes(source) == []
    # a buffer of another function does not count
    other = source + "def g(fig):\n    fig.savefig(out)\n"
    assert len(file_writes(other)) == 1
