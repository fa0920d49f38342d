"""The compiled update step: the drivers turn an algorithm's update steps into compiled calls.

An algorithm writes its update as plain torch maths, in methods listed in its
``compiled_steps``: each takes tensors, returns tensors, and changes nothing but the
tensors of its modules and optimizers (no Python counters, no random generators, no
numpy). Those methods, run as they are, are the eager reference. With
``<stage>.compile`` the driver wraps each in ``torch.compile(fullgraph=True)``: the
forward passes, the loss, the gradients (traced with :func:`torch.autograd.grad`),
Adam (:meth:`flock.learn.optim.LeanAdam.traced_step`) and BatchNorm's running
statistics become one compiled call. The same maths, two speeds; ``tests/learn/test_compile.py``
holds them equal to float tolerance.

When it compiles (docs/performance.md, "The compiled update step"):

- ``<stage>.compile: off``: never (the eager reference);
- ``on``: always; a missing C++ compiler is one clear line;
- ``auto`` (the default): when the run makes at least ``<stage>.compile_min_updates``
  updates. The decision reads the config alone, never the cache, so a run takes the
  same path, and gives the same bits, on a fresh machine and on a warm one.

Compiled graphs are cached on disk (``<stage>.compile_cache``) between runs: a cold
compile costs 10 to 60 s per step, a warm one a few seconds.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from flock.config import RunConfig
from flock.errors import FlockError

#: The C++ compilers inductor looks for on the CPU, after ``$CXX``.
CXX_CANDIDATES = ("g++", "clang++", "c++")


def cache_folder(cfg: RunConfig) -> Path:
    """Where compiled graphs are kept: ``<stage>.compile_cache``, $TORCHINDUCTOR_CACHE_DIR, or ~/.cache/flock/compile."""
    if cfg.compile_cache:
        return Path(cfg.compile_cache).expanduser()
    env = os.environ.get("TORCHINDUCTOR_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "flock" / "compile"


def wants_compile(cfg: RunConfig, updates: int, pays: bool = True) -> bool:
    """Whether a run of ``updates`` updates compiles its steps, from the config alone.

    ``pays``: whether compiling this algorithm's step makes it faster at all (its
    ``compile_pays``); ``auto`` leaves it eager otherwise.
    """
    if cfg.compile == "off":
        return False
    return cfg.compile == "on" or (pays and updates >= cfg.compile_min_updates)


def torch_can_compile() -> bool:
    """Whether this torch traces gradients inside a compiled graph (torch 2.13 does; older ones may not)."""
    import torch._dynamo.config as dynamo_config

    return hasattr(dynamo_config, "trace_autograd_ops") and hasattr(torch.compiler, "set_stance")


def check_toolchain(device: torch.device) -> None:
    """One clear line when this machine cannot compile: no C++ compiler (CPU) or no Triton (CUDA)."""
    if device.type == "cuda":
        try:
            import triton  # noqa: F401
        except ImportError:
            raise FlockError(
                "<stage>.compile=on: compiling for CUDA needs Triton (pip install triton)"
            ) from None
        return
    cxx = os.environ.get("CXX")
    found = shutil.which(cxx) if cxx else None
    if found is None and not cxx:
        found = next((p for p in map(shutil.which, CXX_CANDIDATES) if p), None)
    if found is None:
        wanted = f"CXX={cxx}" if cxx else " or ".join(CXX_CANDIDATES)
        raise FlockError(
            f"<stage>.compile=on: no C++ compiler found ({wanted}); install one (apt-get install g++) "
            "or set <stage>.compile=off"
        )


def prepare_cache(folder: Path) -> Path:
    """Create the cache folder and check that it can be written; one line if not."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".flock-write-test-"):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise FlockError(
            f"<stage>.compile_cache: cannot write the compile cache {folder} ({reason}); "
            "choose another folder or set <stage>.compile=off"
        ) from None
    return folder


def _configure(folder: Path, device: torch.device) -> None:
    """Process-wide settings of dynamo and inductor for flock's compiled steps."""
    import torch._dynamo.config as dynamo_config
    import torch._inductor.config as inductor_config

    os.environ["TORCHINDUCTOR_CACHE_DIR"] = str(folder)
    inductor_config.fx_graph_cache = True
    # Gradients inside the graph: torch.autograd.grad is traced rather than a graph break.
    dynamo_config.trace_autograd_ops = True
    # The recurrent networks' LSTM and GRU are traced too (dynamo skips torch.nn.RNN modules by default).
    dynamo_config.allow_rnn = True
    # Tiny networks: the Python wrapper around each kernel costs more than the kernel (CPU).
    if device.type == "cpu":
        inductor_config.cpp_wrapper = True
    # One entry per algorithm instance of a step: room for many runs in one process (tests, sweeps).
    dynamo_config.cache_size_limit = max(dynamo_config.cache_size_limit, 64)


_STRIDES: dict[tuple[int, ...], tuple[int, ...]] = {}


def _row_major(shape: torch.Size) -> tuple[int, ...]:
    strides = _STRIDES.get(shape)
    if strides is None:
        out, step = [], 1
        for size in reversed(shape):
            out.append(step)
            step *= size
        strides = _STRIDES[tuple(shape)] = tuple(reversed(out))
    return strides


def _canonical(value: Any) -> Any:
    """A tensor (or a tuple of them) with row-major strides, so one compiled graph fits every call.

    A minibatch sliced from a vector step's draws is contiguous in memory but keeps its parent's
    stride on its size-one member axis; a view with the standard strides points at the same
    memory, and the step's guards, which compare strides, see one layout.
    """
    if isinstance(value, tuple):
        return tuple(_canonical(v) for v in value)
    if not isinstance(value, torch.Tensor):
        return value
    strides = _row_major(value.shape)
    if value.stride() == strides:
        return value
    return value.as_strided(value.shape, strides) if value.is_contiguous() else value.contiguous()


class CompiledStep:
    """A compiled update step that records how long its first call (the compile) took."""

    def __init__(self, fn: Callable[..., Any], mode: str | None) -> None:
        self.fn = fn
        self.compiled = torch.compile(fn, fullgraph=True, dynamic=False, mode=mode)
        self.compile_seconds = 0.0
        self._calls = 0

    def __call__(self, *args: Any) -> Any:
        args = tuple(_canonical(a) for a in args)
        if self._calls:
            # One graph per step, called with tensors of one layout: its guards do not fail, and
            # checking them costs about a quarter of a small step. The stance is this call's
            # alone, so nothing else compiled in the process skips its guards.
            try:
                with torch.compiler.set_stance("default", skip_guard_eval_unsafe=True):
                    return self.compiled(*args)
            except RuntimeError as exc:
                if "skip_guard_eval_unsafe" not in str(exc):
                    raise
            return self.compiled(*args)  # another layout: compiles again, guards checked
        start = time.perf_counter()
        out = self.compiled(*args)
        self.compile_seconds = time.perf_counter() - start
        self._calls = 1
        return out


def compile_steps(algo: Any, cfg: RunConfig, updates: int, device: torch.device) -> bool:
    """Compile the algorithm's ``compiled_steps`` when ``cfg`` asks for it; returns whether it did.

    Sets ``algo.compiled`` (an algorithm reads it in ``ready`` to skip its TorchScript
    views) and primes every optimizer's state, since a compiled step cannot create it.
    """
    algo.compiled = False
    if not wants_compile(cfg, updates, algo.compile_pays) or not algo.compiled_steps:
        return False
    if not torch_can_compile():
        if cfg.compile == "auto":
            return False  # an older torch: the eager step
        raise FlockError(
            f"{cfg.section}.compile=on: torch {torch.__version__} cannot compile a training step; use torch 2.13"
        )
    check_toolchain(device)
    _configure(prepare_cache(cache_folder(cfg)), device)
    from flock.learn.optim import LeanAdam

    for value in vars(algo).values():
        if isinstance(value, LeanAdam):
            value.prime()
    # CUDA: CUDA graphs as well (one launch per step); the CPU has none.
    mode = "reduce-overhead" if device.type == "cuda" else None
    for name in algo.compiled_steps:
        setattr(algo, name, CompiledStep(getattr(algo, name), mode))
    algo.compiled = True
    return True


def compile_seconds(algo: Any) -> float:
    """Seconds the compiled steps spent on their first calls (compiling, or loading from the cache)."""
    steps = [getattr(algo, name) for name in getattr(algo, "compiled_steps", ())]
    return sum(s.compile_seconds for s in steps if isinstance(s, CompiledStep))
