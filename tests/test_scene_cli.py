"""``workcell scene``: ground-truth JSON on stdout or a file, and an overview picture."""

from __future__ import annotations

import json

import cv2


def test_scene_json_to_stdout_and_picture(cli, tmp_path):
    image = tmp_path / "scene.png"
    proc = cli("scene", "citrus", "--seed", "4", "--json", "-", "--image", str(image))
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)  # nothing but the JSON on stdout (renderer banners go to stderr)
    assert doc["seed"] == 4 and doc["scenario"] == "citrus"
    assert {f["species"] for f in doc["fruits"]} == {"orange", "lemon"}
    picture = cv2.imread(str(image))
    assert picture is not None and picture.shape[0] > 100 and picture.std() > 10
    assert "renderer" in proc.stderr


def test_scene_json_file_is_reproducible(cli, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert cli("scene", "apple", "--seed", "2", "--json", str(a)).returncode == 0
    assert cli("scene", "apple", "--seed", "2", "--json", str(b)).returncode == 0
    assert a.read_bytes() == b.read_bytes()
