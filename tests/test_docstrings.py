"""The public entry points carry numpydoc docstrings (ROS 2's Python style): every public
argument is documented under ``Parameters``, nothing documented there is not an argument, and
``Returns`` (and ``Raises`` where the call raises) is present and not empty.

The parser is a small one for the numpydoc section layout (a title line underlined with dashes;
entries ``name : type`` at the section's indentation, their description indented below), so the
test needs no extra dependency.
"""

from __future__ import annotations

import inspect
import re

import pytest
from seal_controller.core.nmpc import Nmpc
from seal_observer.core.gpio import Gpio
from seal_planner.core.optimizer import Planner
from seal_planner.core.replan import Replanner
from seal_sim.core.simulator import Simulator

# (entry point, whether it raises on bad input: then a Raises section is required)
ENTRY_POINTS = [
    (Planner.plan, False),  # never raises: a failed PlanResult instead
    (Nmpc.solve, True),
    (Gpio.update, True),
    (Simulator.step, True),
    (Replanner.update, False),
]

_UNDERLINE = re.compile(r"^-{3,}$")


def sections(doc: str) -> dict[str, list[str]]:
    """numpydoc sections of a cleaned docstring: title -> its lines (the summary is '')."""
    lines = doc.splitlines()
    out: dict[str, list[str]] = {"": []}
    title = ""
    i = 0
    while i < len(lines):
        if (
            i + 1 < len(lines)
            and lines[i].strip()
            and _UNDERLINE.match(lines[i + 1].strip())
            and len(lines[i + 1].strip()) == len(lines[i].strip())
        ):
            title = lines[i].strip()
            out[title] = []
            i += 2
            continue
        out[title].append(lines[i])
        i += 1
    return out


def entries(section: list[str]) -> dict[str, str]:
    """``name : type`` entries of a section (names at the section's smallest indentation;
    ``a, b : type`` documents both) -> their description text."""
    body = [ln for ln in section if ln.strip()]
    if not body:
        return {}
    indent = min(len(ln) - len(ln.lstrip()) for ln in body)
    out: dict[str, str] = {}
    current: list[str] = []
    for ln in body:
        if len(ln) - len(ln.lstrip()) == indent:
            names = ln.strip().split(" : ")[0]
            current = []
            for name in names.split(","):
                out[name.strip().lstrip("*")] = current  # type: ignore[assignment]
        else:
            current.append(ln.strip())
    return {k: " ".join(v) for k, v in out.items()}


def public_arguments(func) -> list[str]:
    return [
        n
        for n, p in inspect.signature(func).parameters.items()
        if n not in ("self", "cls")
        and not n.startswith("_")
        and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]


@pytest.mark.parametrize(
    ("func", "raises"), ENTRY_POINTS, ids=[f.__qualname__ for f, _ in ENTRY_POINTS]
)
def test_entry_point_documents_every_argument(func, raises):
    doc = inspect.getdoc(func)
    assert doc, f"{func.__qualname__} has no docstring"
    secs = sections(doc)
    assert "".join(secs[""]).strip(), f"{func.__qualname__}: no summary line"
    assert "Parameters" in secs, f"{func.__qualname__}: no Parameters section"
    documented = entries(secs["Parameters"])
    args = public_arguments(func)
    missing = [a for a in args if a not in documented]
    assert not missing, f"{func.__qualname__}: arguments not documented: {missing}"
    stale = [d for d in documented if d not in args]
    assert not stale, f"{func.__qualname__}: documented but not arguments: {stale}"
    empty = [a for a in args if not documented[a].strip()]
    assert not empty, f"{func.__qualname__}: arguments without a description: {empty}"
    assert entries(secs.get("Returns", [])), f"{func.__qualname__}: no Returns entry"
    if raises:
        assert entries(secs.get("Raises", [])), f"{func.__qualname__}: no Raises entry"


def test_the_parser_finds_sections_entries_and_gaps():
    def f(a, b, c=1, *args, _private=0, **kw):
        """Summary.

        Parameters
        ----------
        a, b : float
            Two numbers [m].
        c : int
            A count.

        Returns
        -------
        float
            Their sum.
        """

    secs = sections(inspect.getdoc(f))
    assert set(secs) == {"", "Parameters", "Returns"}
    assert entries(secs["Parameters"]) == {
        "a": "Two numbers [m].",
        "b": "Two numbers [m].",
        "c": "A count.",
    }
    assert public_arguments(f) == ["a", "b", "c"]

    def g(a, d):
        """Summary.

        Parameters
        ----------
        a : float
        """

    assert "d" not in entries(sections(inspect.getdoc(g))["Parameters"])
    assert entries(sections(inspect.getdoc(g))["Parameters"])["a"] == ""
