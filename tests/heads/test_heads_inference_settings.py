"""Training's check of ``inference.*`` for heads without fast paths: defaults pass, an asked-for fast path and an
unknown key are errors that name the setting."""

from __future__ import annotations

import pytest
from heads_helpers import CONTEXT_DIM, HORIZON, TINY

from dynfly.errors import ConfigError
from dynfly.heads import BSplineHead, MLPHead, SplineDiTHead
from dynfly.heads.inference import check_fast_paths_asked

DEFAULTS = {"dtype": "float32", "cuda_graph": False, "torch_compile": False}


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"dtyp": "bfloat16"}, r"inference\.dtyp='bfloat16': unknown setting; known: dtype, cuda_graph"),
        ({**DEFAULTS, "cuda_graphs": False}, r"inference\.cuda_graphs=False: unknown setting"),
        ({"dtype": "bfloat16"}, r"inference\.dtype='bfloat16': the MLPHead has no inference_dtype"),
        (
            {**DEFAULTS, "torch_compile": True},
            r"inference\.torch_compile=True: the MLPHead has no torch_compile",
        ),
    ],
)
def test_unknown_keys_and_asked_fast_paths_are_named(settings: dict, message: str) -> None:
    """An inverted filter (``k in NO_FAST_PATH and ...``) dropped every unknown key before the check: a misspelt
    ``+inference.dtyp=bfloat16`` passed silently and the run trained and evaluated in float32."""
    with pytest.raises(ConfigError, match=message):
        check_fast_paths_asked(MLPHead(CONTEXT_DIM, HORIZON, hidden_dim=8), settings)


def test_the_no_fast_path_values_pass_for_every_head() -> None:
    """The defaults (and nulls) ask for nothing: no error for heads with or without fast paths."""
    for head in (
        MLPHead(CONTEXT_DIM, HORIZON, hidden_dim=8),
        BSplineHead(CONTEXT_DIM, HORIZON, hidden_dim=8),
        SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY),
    ):
        check_fast_paths_asked(head, DEFAULTS)
        check_fast_paths_asked(head, {"dtype": None, "cuda_graph": None})
        check_fast_paths_asked(head, None)
    check_fast_paths_asked(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY), {**DEFAULTS, "dtype": "bfloat16"})
    with pytest.raises(ConfigError, match=r"inference\.dtyp='bfloat16': unknown setting"):
        check_fast_paths_asked(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY), {"dtyp": "bfloat16"})
