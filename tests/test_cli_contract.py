"""The command-line contract: bad arguments give one line on stderr and exit code 2, never a traceback."""

import json

import pytest

from tests.helpers.cli import run_cli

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


def test_unwritable_outputs_are_refused_before_any_work(tmp_path):
    """An output path that cannot be written (under a file, or a folder where a file goes, or a file
    where the report's folder goes) is one line and exit code 2 at once, not a traceback after the run."""
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    cases = [
        ("plan-bench", "apple", "--queries", "1", "--log", str(a_file / "reach.log")),
        ("plan-bench", "apple", "--queries", "1", "--json", str(tmp_path)),
        ("run", "apple", "--json", str(a_file / "deeper" / "run.json")),
        ("run", "apple", "--video", str(a_file / "run.mp4")),
        ("scene", "apple", "--image", str(tmp_path)),
        ("bench", "apple", "--report", str(a_file)),
        ("bench", "apple", "--db", str(a_file / "b.sqlite")),
        ("strategy", "train", "--model", str(a_file / "m.json")),
    ]
    for args in cases:
        proc = run_cli(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in proc.stderr, (args, proc.stderr)
        assert proc.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]  # nothing half-written


def test_every_option_of_every_command_has_help_text():
    import argparse

    from workcell.cli import build_parser

    def walk(parser, name):
        for action in parser._actions:  # argparse has no public walk over its actions
            if isinstance(action, argparse._SubParsersAction):
                for sub_name, sub in action.choices.items():
                    yield from walk(sub, f"{name} {sub_name}")
            elif not isinstance(action, argparse._HelpAction):
                yield name, action

    silent = [f"{name} {'/'.join(a.option_strings) or a.dest}" for name, a in walk(build_parser(), "workcell")
              if not (a.help or "").strip()]
    assert silent == []


NATIVE_CHATTER = ("EGL", "GL_", "ven = ", "Vendor = ", "Version = ", "Renderer = ", "Destroy EGL", "pybullet build time",
                  "b3Printf", "argv[")


@pytest.mark.parametrize(("command", "with_image"), [("scene", True), ("perceive", False)])
def test_native_library_chatter_stays_off_the_terminal(cli, tmp_path, command, with_image):
    """The EGL plugin's start-up and farewell lines and pybullet's banner: not on either stream, unless
    --verbose; standard output carries the JSON document alone."""
    args = [command, "apple", "--seed", "0", *(["--image", str(tmp_path / "x.png")] if with_image else [])]
    proc = cli(*args, "--json", "-", timeout=300)
    assert proc.returncode == 0, proc.stderr
    json.loads(proc.stdout)  # nothing but the document
    chatter = [line for line in proc.stderr.splitlines() if line.startswith(NATIVE_CHATTER)]
    assert chatter == [], proc.stderr
    verbose = cli("-v", *args, "--json", str(tmp_path / "v.json"), timeout=300)
    assert verbose.returncode == 0 and "EGL" in verbose.stderr


BAD_BENCHMARK_ARGS = [
    ("colour_light.py", "--seed", "-1"),
    ("colour_light.py", "--options", "bogus"),
    ("colour_light.py", "--scenarios", "apple,nosuch"),
    ("cluster_perception.py", "--seeds", "0"),
    ("cluster_perception.py", "--scenario", "nosuch"),
]


@pytest.mark.parametrize("args", BAD_BENCHMARK_ARGS, ids=[" ".join(a) for a in BAD_BENCHMARK_ARGS])
def test_benchmark_scripts_refuse_bad_arguments_in_one_line_before_any_work(args, tmp_path):
    import subprocess
    import sys

    from tests.helpers.cli import REPO

    out = tmp_path / "out.json"
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / args[0]), *args[1:], "--json", str(out)],
                          capture_output=True, text=True, cwd=REPO, timeout=120, check=False)
    assert proc.returncode == 2, proc.stderr
    ours = [ln for ln in proc.stderr.splitlines() if ln.strip() and not ln.startswith("pybullet build time")]
    assert len(ours) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout == "" and not out.exists()
