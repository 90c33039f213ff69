"""Shared pieces of the fuzz tests: Hypothesis settings, file writing, byte mutations."""

from __future__ import annotations

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

#: the fuzz tests' Hypothesis settings (derandomised: the same examples on every run)
FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


def write(tmp_path, name, content) -> str:
    """Write ``content`` (str or bytes) to ``tmp_path / name``; its path as a string."""
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(p)


def mutated(data, good: str) -> bytes:
    """``good`` with one byte changed, inserted or dropped, or cut anywhere (drawn from
    Hypothesis ``data``)."""
    raw = bytearray(good.encode())
    op = data.draw(st.sampled_from(["replace", "insert", "delete", "truncate"]))
    i = data.draw(st.integers(0, len(raw) - 1))
    b = data.draw(st.integers(0, 255))
    if op == "replace":
        raw[i] = b
    elif op == "insert":
        raw.insert(i, b)
    elif op == "delete":
        del raw[i]
    else:
        raw = raw[:i]
    return bytes(raw)
