"""``workcell grasp``: the grasp lab on the command line (JSON contract in docs/architecture.md)."""

from __future__ import annotations

import logging
import sys

from workcell.core.errors import InputError
from workcell.core.output import write_json
from workcell.lab.grasp_lab import GraspRequest, grasp_trial
from workcell.robot.hand import DEFAULT_GRIP_FORCE_N

log = logging.getLogger(__name__)


def run(args) -> int:
    request = GraspRequest(
        configuration=args.configuration,
        shape=args.object,
        size_m=tuple(args.size),
        mass_kg=args.mass,
        pull_n=args.pull,
        force_n=args.force if args.force is not None else DEFAULT_GRIP_FORCE_N,
    ).validated(source="arguments")
    if args.image and not str(args.image).lower().endswith((".png", ".jpg", ".jpeg")):
        raise InputError("workcell grasp", "--image", f"{args.image!r} must end in .png or .jpg")
    result = grasp_trial(request, image_path=args.image)
    doc = result.to_json()
    touching = result.phalanges_touching()
    sys.stderr.write(
        f"configuration {doc['configuration']} ({doc['configuration_name']}) on a {request.shape} "
        f"{'x'.join(f'{s * 1000:g}' for s in request.size_m)} mm, {request.mass_kg:g} kg, pull {request.pull_n:g} N: "
        f"{'HELD' if result.held else 'NOT HELD'}; slip {result.slip_m * 1000:.1f} mm; "
        f"max contact force {result.max_contact_force_n:.1f} N; touching "
        + ", ".join(f"finger {f}: {'/'.join(ph) or '-'}" for f, ph in touching.items()) + "\n"
    )
    write_json(args.json, doc)
    return 0
