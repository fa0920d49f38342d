"""numba's kernel cache is dropped when any file the kernels are built from changes."""

from __future__ import annotations

import shutil
from pathlib import Path

from flock.world import kernel_cache

WORLD = Path(kernel_cache.__file__).parent


def world_copy(tmp_path: Path) -> Path:
    folder = tmp_path / "world"
    folder.mkdir()
    for name in kernel_cache.SOURCES:
        shutil.copy(WORLD / name, folder / name)
    return folder


def fake_cache(folder: Path) -> list[Path]:
    cache = folder / "__pycache__"
    cache.mkdir(exist_ok=True)
    files = [cache / "label_kernels.label_kernel-40.py311.nbi", cache / "kernels.transition_kernel-33.py311.nbc"]
    for f in files:
        f.write_bytes(b"compiled")
    (cache / "sim.cpython-311.pyc").write_bytes(b"bytecode")
    return files


def test_a_changed_helper_module_drops_every_kernels_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    folder = world_copy(tmp_path)
    files = fake_cache(folder)
    assert kernel_cache.drop_stale_cache(folder)  # no stamp yet: nothing vouches for the cache
    assert not any(f.exists() for f in files)
    assert (folder / "__pycache__" / "sim.cpython-311.pyc").exists()  # not a kernel's
    files = fake_cache(folder)
    assert not kernel_cache.drop_stale_cache(folder)  # unchanged sources keep it
    assert all(f.exists() for f in files)
    with open(folder / "kernel_parts.py", "a") as f:
        f.write("\n# a change\n")
    assert kernel_cache.drop_stale_cache(folder)
    assert not any(f.exists() for f in files)
    files = fake_cache(folder)
    (folder / "sim.py").write_text((folder / "sim.py").read_text().replace("TIE_TOL", "TIE_TOL ", 1))
    assert kernel_cache.drop_stale_cache(folder)
    assert not any(f.exists() for f in files)


def test_an_own_cache_dir_is_left_alone(tmp_path, monkeypatch):
    folder = world_copy(tmp_path)
    files = fake_cache(folder)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "elsewhere"))
    assert not kernel_cache.drop_stale_cache(folder)
    assert all(f.exists() for f in files)
