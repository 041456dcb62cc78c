"""deploy/: the cluster recipe runs this project's study command, and installs this project."""

import shlex
from pathlib import Path

import pytest

from memetic_mj.analysis.study import load_study
from memetic_mj.cli import build_parser

DEPLOY = Path(__file__).resolve().parent.parent / "deploy"


def _study_args() -> list[str]:
    line = next(x for x in (DEPLOY / "study.sh").read_text().splitlines() if x.startswith("exec memetic-mj "))
    return [a for a in shlex.split(line)[2:] if a != "$@"]


def test_the_study_script_is_the_full_physics_study_on_ray():
    a = build_parser().parse_args(_study_args())
    assert a.command == "reproduce" and a.backend == "mujoco" and a.runs == 100
    assert a.executor == "ray" and a.ray_address == "auto" and a.chunk_runs == 1 and a.threads == 1
    assert a.only is None and a.study is None  # every experiment of the paper's study
    assert len(load_study().experiments) == 9
    assert "bash ~/memetic-mj/deploy/study.sh" in (DEPLOY / "README.md").read_text()


def test_the_cluster_file_mounts_and_installs_this_checkout():
    yaml = pytest.importorskip("yaml", reason="PyYAML comes with the [ray] extra")
    cfg = yaml.safe_load((DEPLOY / "ray-cluster.yaml").read_text())
    assert cfg["file_mounts"] == {"~/memetic-mj": "."}
    assert any("pip install" in c and "memetic-mj[ray]" in c for c in cfg["setup_commands"])
    assert cfg["head_node_type"] in cfg["available_node_types"]
    workers = [t for n, t in cfg["available_node_types"].items() if n != cfg["head_node_type"]]
    cores = sum(t["resources"]["CPU"] * t["min_workers"] for t in workers)
    assert cores == 256  # the README's projection is for 256 cores
    assert "py311" in cfg["docker"]["image"]  # the project needs Python >= 3.11
    assert any("--num-cpus=32" in c for c in cfg["worker_start_ray_commands"])
