"""numpy's CPU dispatch as the simgen command pins it (simgen.core.dispatch,
docs/determinism.md): an AVX-512 host computes numpy's maths as an AVX2 host does."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from simgen.core.dispatch import AVX512_TARGETS, DISPATCH_ENV, numpy_dispatch, pin_numpy_dispatch

REPO = Path(__file__).resolve().parents[1]
HIGH = set(AVX512_TARGETS.split())


def _has_avx512() -> bool:
    try:
        return " avx512f " in Path("/proc/cpuinfo").read_text().replace("\n", " ")
    except OSError:
        return False


def _after(code: str, env: dict[str, str] | None = None) -> dict:
    """Run ``code`` in a fresh interpreter (the environment without the test suite's own pin,
    plus ``env``), then print numpy's dispatch and the variable as the process ended."""
    script = (f"{code}\nimport json, os\nfrom simgen.core.dispatch import numpy_dispatch\n"
              f"print(json.dumps({{'dispatch': numpy_dispatch(), "
              f"'env': os.environ.get({DISPATCH_ENV!r})}}))")
    base = {k: v for k, v in os.environ.items() if k != DISPATCH_ENV}
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True,
                          text=True, env={**base, **(env or {})}, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


SIMGEN_COMMAND = """
import contextlib, io
from simgen.cli import main
with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):
    main(["info", "--help"])  # imports the command's module, numpy with it
"""
TRAIN_COMMAND = """
import contextlib, io, runpy, sys
sys.argv = ["train", "--help"]
with contextlib.suppress(SystemExit), contextlib.redirect_stdout(io.StringIO()):
    runpy.run_module("train", run_name="__main__")
"""


@pytest.mark.parametrize("code", [SIMGEN_COMMAND, TRAIN_COMMAND], ids=["simgen", "train"])
def test_the_commands_compute_as_an_avx2_host(code):
    got = _after(code)
    assert got["env"] == AVX512_TARGETS
    assert "X86_V3" in got["dispatch"] and not HIGH & set(got["dispatch"])


def test_a_dispatch_the_user_set_is_kept():
    got = _after(SIMGEN_COMMAND, {DISPATCH_ENV: ""})  # empty: every target numpy has
    assert got["env"] == ""
    if _has_avx512():
        assert "X86_V4" in got["dispatch"]


def test_a_process_that_imported_numpy_first_keeps_its_dispatch():
    got = _after("import numpy\n" + SIMGEN_COMMAND)
    assert got["env"] is None  # its workers would otherwise dispatch other than itself
    if _has_avx512():
        assert "X86_V4" in got["dispatch"]


def test_where_the_pin_applies():
    env: dict[str, str] = {}
    assert pin_numpy_dispatch(env, "x86_64", (2, 4)) and env == {DISPATCH_ENV: AVX512_TARGETS}
    assert not pin_numpy_dispatch(env, "x86_64", (2, 4))  # set already: kept
    for machine, version in (("aarch64", (2, 4)), ("arm64", (3, 0)), ("x86_64", (2, 3))):
        env = {}
        assert not pin_numpy_dispatch(env, machine, version) and env == {}
    assert pin_numpy_dispatch({}, "AMD64", (3, 1))
    # This process imported numpy long ago: os.environ is not touched.
    before = os.environ.get(DISPATCH_ENV)
    assert not pin_numpy_dispatch()
    assert os.environ.get(DISPATCH_ENV) == before
    assert numpy_dispatch() and all(isinstance(t, str) for t in numpy_dispatch())


def test_the_model_cache_keys_a_harbour_by_the_dispatch():
    """A harbour's textures follow numpy's dispatch in their last bits: a cache shared by
    hosts (or a user's own switch) never serves one dispatch's harbour to another."""
    if not _has_avx512():
        pytest.skip("one dispatch only on this host")
    code = ("from simgen.render.model_cache import model_key\n"
            "print(model_key({'seed': 0}, None, {'fovy': 90}))\n")
    keys = {}
    for name, value in (("own", ""), ("avx2", AVX512_TARGETS)):
        base = {k: v for k, v in os.environ.items() if k != DISPATCH_ENV}
        done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                              text=True, env={**base, DISPATCH_ENV: value}, timeout=120)
        assert done.returncode == 0, done.stderr[-2000:]
        keys[name] = done.stdout.split()[-1]
    assert keys["own"] != keys["avx2"]
