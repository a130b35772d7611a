"""Where a PyYAML parse error points, read once for every one-line message that names a broken YAML file."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class YamlErrorMark:
    """What a PyYAML error says went wrong (``problem``, whitespace folded to one line), in which enclosing
    construct (``context``, or None) and where: ``line`` and ``column`` 1-based, both None when unmarked."""

    problem: str
    context: str | None
    line: int | None
    column: int | None


def yaml_error_mark(error: Exception) -> YamlErrorMark:
    """The parts of a ``yaml.YAMLError`` (a ``MarkedYAMLError`` has a problem mark; others only a text)."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or " ".join(str(error).split())
    return YamlErrorMark(
        problem=problem,
        context=getattr(error, "context", None),
        line=None if mark is None else mark.line + 1,
        column=None if mark is None else mark.column + 1,
    )


def describe_yaml_error(file: object, error: Exception) -> str:
    """``FILE:LINE:COLUMN: YAML syntax error: PROBLEM (CONTEXT)`` (``FILE`` alone when unmarked), the form editors
    and terminals turn into a link to the place."""
    mark = yaml_error_mark(error)
    where = str(file) if mark.line is None else f"{file}:{mark.line}:{mark.column}"
    return f"{where}: YAML syntax error: {mark.problem}" + (f" ({mark.context})" if mark.context else "")
