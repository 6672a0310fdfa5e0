"""``workcell urdf build`` and ``workcell urdf check``: regenerate and validate the robot description."""

from __future__ import annotations

import sys

import urdf


def run(args) -> int:
    if args.urdf_command == "build":
        from urdf.generate import build

        for path in build():
            sys.stderr.write(f"wrote {path}\n")
        return 0
    from workcell.lab.urdf_check import check

    report = check(urdf.urdf_path(), urdf.srdf_path())
    for line in report.lines():
        sys.stderr.write(line + "\n")
    return report.exit_code
