"""The command-line contract: bad arguments give one line on stderr and exit code 2, never a traceback."""

import pytest
from conftest import run_cli

BAD_ARGS = [
    ("grasp", "--configuration", "7", "--object", "sphere", "--size", "0.07"),
    ("grasp", "--configuration", "4", "--object", "sphere", "--size", "-1"),
    ("grasp", "--configuration", "4", "--object", "torus", "--size", "0.07"),
    ("grasp", "--configuration", "4", "--object", "sphere", "--size", "nan"),
    ("grasp", "--configuration", "4", "--object", "sphere", "--size", "0.07", "--mass", "-0.2"),
    ("run", "apple", "--episodes", "0"),
    ("run", "apple", "--seed", "x"),
    ("plan-bench", "apple", "--time-limit", "inf"),
    ("nonsense",),
]


@pytest.mark.parametrize("args", BAD_ARGS, ids=[" ".join(a) for a in BAD_ARGS])
def test_bad_arguments_one_line_exit_2(args):
    proc = run_cli(*args)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
