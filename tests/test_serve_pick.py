"""``POST /pick`` of the grasp service: the answer ``cadgrasp pick`` gives, bad input answered with
its one-line message, and nothing read outside the server's read roots."""
from __future__ import annotations

import json
import shutil

import pytest

pytest.importorskip("httpx")
pytest.importorskip("fastapi")

from test_serve import EXAMPLE, Server  # noqa: E402 - after the skips: the module needs httpx

SCENE = EXAMPLE.parent / "cell" / "scene.json"


@pytest.fixture(scope="module")
def cell(cli, tmp_path_factory):
    """The example cell and the example part planned with the catalogue cups, in a read root of a
    server started for it."""
    folder = tmp_path_factory.mktemp("cell")
    (folder / "cell").mkdir()
    shutil.copy(EXAMPLE, folder / EXAMPLE.name)
    for name in ("scene.json", "fixture.step"):
        shutil.copy(SCENE.parent / name, folder / "cell" / name)
    grasps = folder / "plate_grasps.json"
    cups = EXAMPLE.parents[1] / "src" / "cadgrasp" / "tools" / "catalogue" / "suction_cups.json"
    assert cli("plan", folder / EXAMPLE.name, "--tools", cups, "--material", "aluminium", "-o", grasps,
               "--quiet").returncode == 0
    server = Server(cli, "--socket", folder / "cadgrasp.sock", "--jobs", "1", "--read-root", folder)
    yield {"folder": folder, "grasps": grasps, "scene": folder / "cell" / "scene.json", "server": server}
    assert server.stop() == 0


@pytest.mark.slow
def test_pick_through_the_server_is_the_commands_answer(cell, cli, tmp_path):
    body = {"grasps_path": str(cell["grasps"]), "scene_path": str(cell["scene"]), "part_pose": "1",
            "at": "0,0,10,30", "top": 3}
    answer = cell["server"].client.post("/pick", json=body)
    assert answer.status_code == 200, answer.text
    served = answer.json()
    out = tmp_path / "picks.json"
    assert cli("pick", cell["grasps"], "--scene", cell["scene"], "--part-pose", "1", "--at", "0,0,10,30", "--top", "3",
               "-o", out, "--quiet").returncode == 0
    written = json.loads(out.read_text())
    assert served["picks"] == written["picks"] and served["refused"] == written["refused"]
    assert len(served["picks"]) >= 1


@pytest.mark.slow
def test_bad_pick_requests_get_the_one_line_message(cell, tmp_path):
    client = cell["server"].client
    bad_pose = {"grasps_path": str(cell["grasps"]), "scene_path": str(cell["scene"]),
                "part_pose": [[2, 0, 0, 0], [0, 2, 0, 0], [0, 0, 2, 0], [0, 0, 0, 1]]}
    answer = client.post("/pick", json=bad_pose)
    assert answer.status_code == 400 and "not orthonormal" in answer.json()["detail"]
    outside = tmp_path / "scene.json"
    shutil.copy(cell["scene"], outside)
    answer = client.post("/pick", json={**bad_pose, "scene_path": str(outside), "part_pose": "1", "at": "0,0,10,0"})
    assert answer.status_code == 403 and "outside the folders" in answer.json()["detail"]
    assert client.post("/pick", json={"scene_path": str(cell["scene"])}).status_code == 422
