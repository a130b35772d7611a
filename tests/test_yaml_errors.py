"""yaml_error_mark: the 1-based place, problem and context of a PyYAML error, and the unmarked case."""

import pytest
import yaml

from dynfly.yaml_errors import yaml_error_mark


def test_a_marked_error_gives_its_one_based_line_column_problem_and_context() -> None:
    with pytest.raises(yaml.YAMLError) as caught:
        yaml.safe_load("a: 1\nb: [1, 2\n")
    mark = yaml_error_mark(caught.value)
    # the unclosed flow sequence is found at the end of the stream: line 3, column 1 (1-based)
    assert (mark.problem, mark.line, mark.column) == ("expected ',' or ']', but got '<stream end>'", 3, 1)
    assert mark.context == "while parsing a flow sequence"


def test_an_unmarked_error_keeps_its_text_on_one_line() -> None:
    mark = yaml_error_mark(yaml.YAMLError("first line\n   second line"))
    assert mark == type(mark)(problem="first line second line", context=None, line=None, column=None)
