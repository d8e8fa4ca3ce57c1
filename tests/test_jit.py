"""The compiled-kernel cache (formation_env._jit): keyed on every kernel source, wherever it
lives; never numba's own fallbacks (``__pycache__`` beside the sources, keyed on one file);
in memory, with one warning, when nothing can be written.

Most cases run a tiny two-file kernel in a fresh interpreter (the cache location is decided
once per process); one runs the real env step with nowhere to write (~10 s of compiling).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from formation_env import _jit

ROOT = Path(__file__).resolve().parents[1]

# Every child: a fresh interpreter; TEST_TEMPDIR stands in for tempfile.gettempdir(), which
# would otherwise fall back to a writable /tmp whatever TMPDIR says.
PRELUDE = """
import json, os, sys, tempfile
tempfile.tempdir = os.environ.get("TEST_TEMPDIR") or None
"""

# A kernel whose result comes from an inlined function in another file, the callee made part
# of the cache key the way formation_env's own inlined modules are (KERNEL_SOURCES).
CALLEE = "from formation_env._jit import inline\n\n\n@inline\ndef value():\n    return {}\n"
KERNEL = ("from callee import value\n\nfrom formation_env._jit import jit\n\n\n"
          "@jit\ndef f():\n    return value()\n")
RUN_KERNEL = PRELUDE + """
from pathlib import Path
src = os.environ["TEST_SRC"]
sys.path.insert(0, src)
from formation_env import _jit
_jit.KERNEL_SOURCES += (Path(src) / "callee.py",)
import kern
{before_call}
print(json.dumps({{"value": kern.f(), "hits": sum(kern.f.stats.cache_hits.values()),
                  "dir": _jit.cache_dir()}}))
"""


def _child_env(**env: str | None) -> dict[str, str]:
    """This environment without any numba/XDG setting, plus ``env`` (None: unset)."""
    out = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_", "TEST_"))}
    out["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    out["PYTHONDONTWRITEBYTECODE"] = "1"  # a same-size edit in the same second must not hit a .pyc
    for key, value in env.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = value
    return out


def _run_child(script: str, **env: str | None) -> tuple[dict, list[str], list[str]]:
    """Run ``script`` in a fresh interpreter: (its last stdout line as JSON, cache-warning
    lines, the "compiling" notice lines)."""
    proc = subprocess.run([sys.executable, "-c", script], env=_child_env(**env), capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    # The only stderr lines mentioning a cache must be our warning (numba's would, too); the
    # indented ones are the source lines the warnings module echoes under each warning.
    warned = [line for line in lines if "cache" in line.lower() and not line.startswith(("  ", COMPILING))]
    compiling = [line for line in lines if line.startswith(COMPILING)]
    return json.loads(proc.stdout.strip().splitlines()[-1]), warned, compiling


def _run(script: str, **env: str | None) -> tuple[dict, list[str]]:
    """:func:`_run_child` without the notice lines."""
    out, warned, _ = _run_child(script, **env)
    return out, warned


COMPILING = "formation_env: compiling the kernels"


def _numba_files(*dirs: Path) -> set[Path]:
    return {p for d in dirs for pattern in ("*.nbi", "*.nbc") for p in d.rglob(pattern)}


@pytest.fixture
def places(tmp_path: Path) -> dict[str, Path]:
    """A kernel's sources, a writable cache and temp dir, and paths no one can create
    (under a regular file: root ignores permission bits, not that)."""
    (tmp_path / "file").write_text("")
    src = tmp_path / "src"
    src.mkdir()
    (src / "callee.py").write_text(CALLEE.format(1))
    (src / "kern.py").write_text(KERNEL)
    (tmp_path / "tmp").mkdir()
    return {"src": src, "cache": tmp_path / "cache", "tmp": tmp_path / "tmp",
            "unwritable": tmp_path / "file" / "cache", "no_home": tmp_path / "file" / "home",
            "no_tmp": tmp_path / "file" / "tmp"}


def _where(places: dict[str, Path], where: str) -> dict[str, str]:
    """The child environment for each place the cache can end up in."""
    common = {"TEST_SRC": str(places["src"]), "HOME": str(places["no_home"])}
    if where == "preferred":
        return {**common, "NUMBA_CACHE_DIR": str(places["cache"])}
    if where == "temp":  # NUMBA_CACHE_DIR unwritable: the private temp dir
        return {**common, "NUMBA_CACHE_DIR": str(places["unwritable"]), "TEST_TEMPDIR": str(places["tmp"])}
    assert where == "memory"  # nothing writable
    return {**common, "NUMBA_CACHE_DIR": str(places["unwritable"]), "TEST_TEMPDIR": str(places["no_tmp"])}


@pytest.mark.parametrize("where", ["preferred", "temp", "memory"])
def test_an_edit_of_an_inlined_callee_is_never_served_stale(places, where):
    env = _where(places, where)
    script = RUN_KERNEL.format(before_call="")
    first, warned, announced_first = _run_child(script, **env)
    again, _, announced_again = _run_child(script, **env)
    (places["src"] / "callee.py").write_text(CALLEE.format(2))
    edited, _, announced_edited = _run_child(script, **env)
    if where != "memory":  # a cold cache says, in one line, why the first call takes long
        assert len(announced_first) == 1 and announced_again == [] and len(announced_edited) == 1

    assert (first["value"], again["value"], edited["value"]) == (1, 1, 2)
    if where == "memory":
        assert first["dir"] is None and again["hits"] == 0
        assert len(warned) == 1 and str(places["unwritable"]) in warned[0]
        assert "in memory" in warned[0] and "NUMBA_CACHE_DIR" in warned[0]
    else:
        base = places["cache"] if where == "preferred" else places["tmp"]
        assert first["dir"].startswith(str(base)) and edited["dir"] != first["dir"]
        assert again["hits"] == 1  # it does cache
        assert _numba_files(base)
        if where == "preferred":
            assert warned == []
        else:
            assert len(warned) == 1 and str(places["unwritable"]) in warned[0]
            assert first["dir"] in warned[0] and "NUMBA_CACHE_DIR" in warned[0]
    # numba's fallback, keyed on kern.py alone, is what served the stale result before.
    assert not _numba_files(places["src"])


def test_a_read_only_install_with_nowhere_to_write_compiles_in_memory(places):
    """numba's last resort, ``__pycache__`` beside the sources, unwritable too (as in a
    read-only install): numba raised "cannot cache function ...: no locator available"."""
    (places["src"] / "__pycache__").write_text("")  # no one can create a directory there
    out, warned = _run(RUN_KERNEL.format(before_call=""), **_where(places, "memory"))
    assert out == {"value": 1, "hits": 0, "dir": None}
    assert len(warned) == 1 and str(places["unwritable"]) in warned[0] and "NUMBA_CACHE_DIR" in warned[0]


def test_numbas_locator_override_cannot_bring_back_its_fallbacks(places):
    out, warned = _run(RUN_KERNEL.format(before_call=""), **_where(places, "preferred"),
                       NUMBA_CACHE_LOCATOR_CLASSES="InTreeCacheLocator")
    assert out["dir"].startswith(str(places["cache"])) and not warned
    assert _numba_files(places["cache"]) and not _numba_files(places["src"])


def test_a_cache_that_becomes_unwritable_after_the_check_warns_instead_of_failing(places):
    # Between the decision (at decoration) and the first save, the cache becomes a file.
    spoil = f"import shutil; shutil.rmtree({str(places['cache'])!r}); open({str(places['cache'])!r}, 'w')"
    out, warned = _run(RUN_KERNEL.format(before_call=spoil), **_where(places, "preferred"))
    assert out["value"] == 1
    assert len(warned) == 1 and "cannot save" in warned[0] and "NUMBA_CACHE_DIR" in warned[0]
    assert not _numba_files(places["src"])


def test_the_env_runs_with_nowhere_to_write_and_warns_once(places):
    """Unprivileged user, no home, read-only install: the first reset used to fail with numba's
    "no locator available"; an unwritable NUMBA_CACHE_DIR fell back to __pycache__."""
    script = PRELUDE + """
import numpy as np
import formation_env
from formation_env import _jit
env = formation_env.parallel_env()
env.reset(seed=0)
obs, rewards, *_ = env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
print(json.dumps({"dir": _jit.cache_dir(), "finite": bool(np.isfinite(list(rewards.values())).all())}))
"""
    sources = [ROOT / "formation_env", ROOT / "baselines"]
    before = _numba_files(*sources)
    out, warned = _run(script, **{**_where(places, "memory"), "TEST_SRC": None})
    assert out == {"dir": None, "finite": True}
    assert len(warned) == 1, warned  # once per process, not once per kernel
    assert str(places["unwritable"]) in warned[0] and "NUMBA_CACHE_DIR" in warned[0]
    assert _numba_files(*sources) == before


def test_the_temp_fallback_is_used_only_if_private(tmp_path, monkeypatch):
    """numba's cache files are pickles: a shared directory would let others run code in ours."""
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    base = Path(_jit._temp_base())
    _jit._make_private(str(base))
    assert base.parent == tmp_path and base.stat().st_mode & 0o777 == 0o700
    if hasattr(os, "getuid"):
        base.chmod(0o777)
        with pytest.raises(PermissionError):
            _jit._make_private(str(base))
        base.rmdir()
        (tmp_path / "elsewhere").mkdir(mode=0o700)
        base.symlink_to(tmp_path / "elsewhere")
        with pytest.raises(PermissionError):
            _jit._make_private(str(base))


def test_every_module_with_kernels_is_part_of_the_cache_key():
    users = {p.resolve() for pkg in ("formation_env", "baselines") for p in (ROOT / pkg).rglob("*.py")
             if "from formation_env._jit import" in p.read_text()}
    assert users and users <= {Path(p).resolve() for p in _jit.KERNEL_SOURCES}


def test_editing_any_kernel_source_moves_the_cache(tmp_path, monkeypatch):
    """numba checks a cache against its own file only; the key must cover inlined callees."""
    copies = []
    for i, src in enumerate(_jit.KERNEL_SOURCES):
        dst = tmp_path / f"{i}_{src.name}"
        dst.write_bytes(src.read_bytes())
        copies.append(dst)
    monkeypatch.setattr(_jit, "KERNEL_SOURCES", tuple(copies))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    first = _jit.cache_dir_for()
    assert first.startswith(str(tmp_path / "cache"))
    original = copies[-1].read_bytes()
    copies[-1].write_bytes(original + b"\n# edited\n")
    assert _jit.cache_dir_for() != first
    copies[-1].write_bytes(original)
    assert _jit.cache_dir_for() == first


#: kernels only other kernels call: inlined into their callers' cached code, so a warm cache
#: never compiles them on their own (a cold one does)
_CALLED_FROM_KERNELS_ONLY = {"formation_env.robot.kernels.rk4_range",
                             "formation_env.sim.kernels._ziggurat_lane",
                             "formation_env.envs.kernels.restart_rows"}


def kernel_dispatchers() -> dict:
    """Every numba dispatcher defined in a formation_env/*/kernels.py, by qualified name
    (also imported by _AFTER_WARMUP's fresh process)."""
    import importlib

    from numba.core.registry import CPUDispatcher

    out = {}
    for path in sorted((ROOT / "formation_env").glob("*/kernels.py")):
        name = f"formation_env.{path.parent.name}.kernels"
        out.update({f"{name}.{attr}": obj for attr, obj in vars(importlib.import_module(name)).items()
                    if isinstance(obj, CPUDispatcher) and obj.__module__ == name})
    return out


def test_warmup_leaves_no_kernel_to_compile_later():
    """`formation-env warmup` (the session fixture ran it) compiled every kernel the numpy
    APIs call: none compiles, with its one-line notice, in a user's first call."""
    cold = [name for name, d in kernel_dispatchers().items()
            if d.targetoptions.get("inline") != "always" and not d.signatures]
    assert set(cold) <= _CALLED_FROM_KERNELS_ONLY, sorted(set(cold) - _CALLED_FROM_KERNELS_ONLY)
    for qualified in _CALLED_FROM_KERNELS_ONLY:  # and those really are called only from kernels
        attr = qualified.rpartition(".")[2]
        callers = [p for p in (ROOT / "formation_env").rglob("*.py")
                   if p.name != "kernels.py" and attr in p.read_text(encoding="utf-8")]
        assert not callers, f"{qualified} is called from {callers}: warmup must compile it"


_AFTER_WARMUP = """
import json, sys
import numpy as np
sys.path.insert(0, "tests")
from test_jit import kernel_dispatchers
from formation_env.envs.core import ACTION_LAYERS, FormationCore
from formation_env.envs.scenarios import SCENARIOS
from formation_env.envs.warmup import warmup

def signatures():
    return {name: len(d.signatures) for name, d in kernel_dispatchers().items()}

warmup()
before = signatures()
for scenario in SCENARIOS:
    for layer in ACTION_LAYERS:
        core = FormationCore(2, scenario=scenario, action_layer=layer)
        core.reset(seed=0)
        core.step(np.zeros((2, 3, 2)))
        core.reset(indices=[1])
print(json.dumps({k: [before.get(k), v] for k, v in signatures().items() if before.get(k) != v}))
"""


def test_no_scenario_or_layer_compiles_after_warmup():
    """Every scenario's resets (full, partial) and step at every layer run code warmup
    compiled (the robot sets of test_robots once needed another episode start). In a fresh
    process: a signature is counted when it is compiled or loaded from the cache, so the
    count after warmup() rises only for code warmup did not reach, whatever the cache holds."""
    proc = subprocess.run([sys.executable, "-c", _AFTER_WARMUP], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {}
