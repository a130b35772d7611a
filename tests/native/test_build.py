"""Compiling native sources on first use: the cache, and the reasons reported where they cannot be used."""

from __future__ import annotations

import shutil

import pytest

from dynfly.native import build

SOURCE, NEEDS, FLAGS = "small_rows.c", ("avx512f",), ("-mavx512f", "-mfma", "-fno-math-errno", "-fopenmp")


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch, tmp_path):
    """An empty cache directory and no remembered libraries or reasons (restored afterwards)."""
    monkeypatch.setenv("DYNFLY_CACHE_DIR", str(tmp_path))
    build.load.cache_clear()
    yield tmp_path
    build.load.cache_clear()
    build._reasons.clear()


@pytest.mark.skipif(
    shutil.which("cc") is None or "avx512f" not in build.cpu_flags(), reason="needs cc, AVX-512"
)
def test_a_library_is_compiled_once_into_the_cache(fresh) -> None:
    lib = build.load(SOURCE, NEEDS, FLAGS)
    assert lib is not None and hasattr(lib, "dynfly_encoder_stack_f32")
    (built,) = fresh.glob("small_rows-*.so")
    stamp = built.stat().st_mtime_ns
    build.load.cache_clear()
    assert build.load(SOURCE, NEEDS, FLAGS) is not None
    assert built.stat().st_mtime_ns == stamp  # loaded, not rebuilt
    assert build.unavailable_reason(SOURCE) is None


def test_disabled_by_the_environment(fresh, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DYNFLY_NATIVE", "0")
    assert build.load(SOURCE, NEEDS, FLAGS) is None
    assert build.unavailable_reason(SOURCE) == "disabled by DYNFLY_NATIVE=0"


def test_a_cpu_without_the_instructions_is_reported(fresh, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(build, "cpu_flags", lambda: frozenset({"sse2"}))
    assert build.load(SOURCE, NEEDS, FLAGS) is None
    assert build.unavailable_reason(SOURCE) == "the CPU lacks avx512f"


def test_a_missing_or_failing_compiler_is_reported(fresh, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(build, "cpu_flags", lambda: frozenset(NEEDS))
    monkeypatch.setenv("CC", "no-such-compiler-dynfly")
    assert build.load(SOURCE, NEEDS, FLAGS) is None
    assert build.unavailable_reason(SOURCE) == "no C compiler ('no-such-compiler-dynfly' not on PATH)"
    build.load.cache_clear()
    monkeypatch.setenv("CC", "false")  # exits 1 without output
    assert build.load(SOURCE, NEEDS, FLAGS) is None
    assert build.unavailable_reason(SOURCE).startswith("compiling small_rows.c failed")
    assert not list(fresh.glob("*.so"))  # nothing half-built is left to load


@pytest.mark.skipif(
    shutil.which("cc") is None or "avx512f" not in build.cpu_flags(), reason="needs cc, AVX-512"
)
def test_a_compiler_without_the_amx_flags_still_gives_the_float32_kernels(fresh, monkeypatch) -> None:
    from dynfly.native import small_rows

    monkeypatch.setattr(small_rows, "_amx_cpu", lambda: True)
    monkeypatch.setattr(small_rows, "_AMX_FLAGS", ("-mno-such-amx-flag",))
    small_rows._library.cache_clear()
    try:
        lib = small_rows._library()
        assert lib is not None and hasattr(lib, "dynfly_encoder_stack_f32")
        assert not hasattr(lib, "dynfly_encoder_stack_bf16")
        assert build.unavailable_reason(SOURCE) is None  # the fallback loaded
    finally:
        small_rows._library.cache_clear()  # later tests load the machine's own build again


def test_the_build_key_covers_the_source_its_headers_and_the_command() -> None:
    command = ["cc", "-O3", "-mavx512f"]
    key = build.build_key(b"int f(void);", {"a.h": b"#define A 1"}, command)
    assert len(key) == 16
    assert key == build.build_key(b"int f(void);", {"a.h": b"#define A 1"}, list(command))
    assert key != build.build_key(b"int f(void);", {"a.h": b"#define A 2"}, command)  # a header's text
    assert key != build.build_key(b"int f(void);", {"b.h": b"#define A 1"}, command)  # its name
    assert key != build.build_key(b"int f(void);", {"a.h": b"#define A 1"}, [*command, "-mfma"])
    assert key != build.build_key(b"int g(void);", {"a.h": b"#define A 1"}, command)


def test_the_amx_build_needs_every_amx_flag(monkeypatch: pytest.MonkeyPatch) -> None:
    """The AMX flavour is built only where ``/proc/cpuinfo`` lists all of tile, bf16 tiles and AVX512-BF16/BW/VL."""
    from dynfly.native import small_rows

    everything = frozenset({"avx512f", *small_rows._AMX_CPU})
    monkeypatch.setattr(small_rows, "cpu_flags", lambda: everything)
    assert small_rows._amx_cpu()
    for missing in small_rows._AMX_CPU:
        monkeypatch.setattr(small_rows, "cpu_flags", lambda missing=missing: everything - {missing})
        assert not small_rows._amx_cpu(), missing
