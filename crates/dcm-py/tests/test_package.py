"""The package itself: its public names, their docstrings, the exceptions, and stubs that
declare every native class, member and function."""

from __future__ import annotations

import inspect
import re
from importlib import resources
from pathlib import Path

import pytest

import dcm

HERE = Path(__file__).parent


def public_members(obj):
    return [(n, getattr(obj, n)) for n in dir(obj) if not n.startswith("_")]


def test_every_public_name_has_a_docstring() -> None:
    for name in dcm.__all__:
        obj = getattr(dcm, name)
        if isinstance(obj, (str, int)):
            continue
        assert inspect.getdoc(obj), name
        if inspect.isclass(obj) and not issubclass(obj, BaseException):
            for member, value in public_members(obj):
                if callable(value) or isinstance(value, property) or type(value).__name__ == "getset_descriptor":
                    assert inspect.getdoc(getattr(obj, member)), f"{name}.{member}"
    for name in ("playback", "execute"):
        assert inspect.getdoc(getattr(dcm.sim, name)), name


def test_exceptions_carry_their_status() -> None:
    statuses = {
        dcm.InvalidArgument: "INVALID_ARGUMENT",
        dcm.Infeasible: "INFEASIBLE",
        dcm.DeadlineExceeded: "DEADLINE_EXCEEDED",
        dcm.Cancelled: "CANCELLED",
        dcm.Unavailable: "UNAVAILABLE",
        dcm.Internal: "INTERNAL",
    }
    for cls, status in statuses.items():
        e = cls("what was wrong")
        assert isinstance(e, dcm.DcmError) and e.status == status and e.message == "what was wrong" and e.plan is None
        assert repr(e) == f"{cls.__name__}('what was wrong')"
    assert issubclass(dcm.InvalidArgument, ValueError) and issubclass(dcm.Unavailable, ConnectionError)
    assert issubclass(dcm.DeadlineExceeded, TimeoutError)


def test_the_stubs_and_the_typed_marker_are_installed() -> None:
    package = resources.files("dcm")
    assert (package / "py.typed").is_file()
    stubs = (package / "_native.pyi").read_text()
    for name in ("class Plan", "class Client", "def plan(", "def solve(", "class SimTrace", "def sim_execute("):
        assert name in stubs, name


def test_the_stubs_declare_every_native_class_member_and_function() -> None:
    from dcm import _native

    stubs = (resources.files("dcm") / "_native.pyi").read_text()
    missing = []
    for name, obj in vars(_native).items():
        if name.startswith("_") or isinstance(obj, (str, int, float)) or inspect.ismodule(obj):
            continue
        if inspect.isclass(obj):
            if issubclass(obj, BaseException):
                continue
            # The class's block: from its `class` line to the next line that is not indented.
            block = re.search(rf"^class {re.escape(name)}\b.*?(?=^\S|\Z)", stubs, re.S | re.M)
            if block is None:
                missing.append(name)
                continue
            for member, _ in public_members(obj):
                if not re.search(rf"^\s+(def )?{re.escape(member)}\b", block.group(0), re.M):
                    missing.append(f"{name}.{member}")
        elif callable(obj) and not re.search(rf"^def {re.escape(name)}\(", stubs, re.M):
            missing.append(name)
    assert not missing, f"in the native module but not in _native.pyi: {missing}"


def test_the_example_plans_plays_back_and_saves_a_plot(tmp_path: Path) -> None:
    import subprocess
    import sys

    example = HERE.parents[2] / "examples" / "python" / "plan_and_plot.py"
    done = subprocess.run([sys.executable, str(example), "--out", str(tmp_path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "played back in dcm-sim" in done.stdout and "goal reached: True" in done.stdout
    assert (tmp_path / "box_translate_rotate.png").read_bytes().startswith(b"\x89PNG")
    assert dcm.Plan.from_json((tmp_path / "box_translate_rotate.json").read_text()).task == "box_translate_rotate"
