"""Passes spread over Ray workers (beamviz/cluster.py) against the invariant: the image one
process renders with the same scene, seed and passes.

Every test shares the session's local Ray instance (`ray_session`); the workers use the CPU
backend here, and tests/gpu/test_cluster_gpu.py runs them with their own EGL contexts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz import cli
from beamviz.checkpoint import AheadRange, Checkpoint, scene_hash
from beamviz.output.exr import read_exr
from beamviz.render import Renderer, make_backend
from beamviz.resources import find_scene
from beamviz.scene import model as m
from beamviz.scene.load import load_scene
from beamviz.scene.prepare import prepare
from tests.unit.test_interrupt import CPU_FILM, ENDLESS, finish, wait_for

SEED = 5


def tiny_scene() -> m.Scene:
    scene = load_scene(find_scene("spotlight_fog"))
    return replace(scene, film=replace(scene.film, width=16, height=16),
                   render=replace(scene.render, beams_per_pass=500, seed=SEED))


def one_process(scene: m.Scene, passes: int, backend: str = "cpu") -> np.ndarray:
    prepared = prepare(scene)
    renderer = Renderer(prepared, make_backend(prepared, backend))
    try:
        renderer.run(passes)
        return renderer.image
    finally:
        renderer.close()


def max_relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """max |a - b| / |b| over the pixels; a pixel where b is 0 must be 0 in a too."""
    diff = np.abs(a - b)
    relative = np.divide(diff, np.abs(b), out=np.where(diff == 0, 0.0, np.inf), where=b != 0)
    return float(relative.max())


def start(scene: m.Scene, workers: int, **kwargs):
    from beamviz.cluster import ClusterRender

    return ClusterRender(scene, prepare(scene), backend="cpu", estimator="bb1d",
                         workers=workers, **kwargs)


def test_two_workers_give_the_single_process_image(ray_session) -> None:
    scene = tiny_scene()
    cluster = start(scene, 2, range_passes=2)
    try:
        assert cluster.run(9) == 9  # 5 ranges: the last one is short
        image = cluster.image
        ranges = cluster.counters.values["Cluster/ranges"]
        # A time budget stops handing out ranges; the passes merged are still 1..k.
        assert cluster.run(10_000, time_budget=1e-3) < 10_000
        budgeted, budgeted_passes = cluster.image, cluster.average.passes
    finally:
        cluster.close()
    assert ranges == 5
    assert max_relative_difference(image, one_process(scene, 9)) <= 1e-9
    assert image.max() > 0
    assert budgeted_passes > 9
    assert max_relative_difference(budgeted, one_process(scene, budgeted_passes)) <= 1e-9


def test_a_killed_worker_loses_no_passes(ray_session, caplog,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    from beamviz.cluster import ClusterRender

    real_merge = ClusterRender._merge

    def kill_at_first_range(self, result, on_pass):
        # 2 of the 8 ranges are out: the range the victim holds, or the next it is handed,
        # must run on the other worker.
        os.kill(self.worker_info[1].pid, signal.SIGKILL)
        monkeypatch.setattr(ClusterRender, "_merge", real_merge)
        return real_merge(self, result, on_pass)

    monkeypatch.setattr(ClusterRender, "_merge", kill_at_first_range)
    scene = tiny_scene()
    cluster = start(scene, 2, range_passes=1)
    try:
        assert cluster.run(8) == 8
        image, counters = cluster.image, dict(cluster.counters.values)
    finally:
        cluster.close()
    assert counters["Cluster/ranges re-run"] >= 1
    assert counters["Cluster/ranges"] == 8
    assert max_relative_difference(image, one_process(scene, 8)) <= 1e-9
    lost = [r.getMessage() for r in caplog.records if "lost passes" in r.getMessage()]
    assert lost and all("\n" not in line for line in lost), lost


def render_args(out: Path, *extra: str) -> list[str]:
    return ["render", str(find_scene("spotlight_fog")), "-o", str(out), *CPU_FILM,
            "--seed", str(SEED), "--quiet", *extra]


def test_no_worker_left_is_one_line_and_keeps_the_merged_passes(
        ray_session, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    from beamviz.cluster import ClusterRender

    real_merge = ClusterRender._merge

    def merge_then_kill_all(self, result, on_pass):
        go_on = real_merge(self, result, on_pass)
        if self.average.passes:  # once passes 1..k are merged (a range may come early)
            for info in self.worker_info:
                os.kill(info.pid, signal.SIGKILL)
            monkeypatch.setattr(ClusterRender, "_merge", real_merge)
        return go_on

    monkeypatch.setattr(ClusterRender, "_merge", merge_then_kill_all)
    out = tmp_path / "img.exr"
    rc = cli.main(render_args(out, "--passes", "40", "--workers", "2"))
    err = capsys.readouterr().err
    assert rc == cli.EXIT_NO_BACKEND, err
    errors = [line for line in err.splitlines() if "error" in line]
    assert len(errors) == 1 and errors[0].startswith("beamviz: error: no worker left"), err
    pixels, meta = read_exr(out)
    passes = int(meta["passes"])
    assert meta["complete"] == "no" and 1 <= passes < 40
    assert f"{out} holds {passes} passes" in errors[0]
    assert np.array_equal(pixels, one_process(tiny_scene(), passes).astype(np.float32))


def test_ctrl_c_keeps_the_passes_and_resumes_on_another_worker_count(
        ray_session, tmp_path: Path, capsys) -> None:
    exr, ck = tmp_path / "stopped.exr", tmp_path / "stopped.ck.npz"
    args = render_args(exr, "--passes", ENDLESS, "--checkpoint", str(ck),
                       "--checkpoint-every", "2", "--workers", "2")
    # In a session of its own, so that the SIGINT goes to the whole process group, Ray's
    # processes included, as a terminal's Ctrl-C does.
    proc = subprocess.Popen([sys.executable, "-m", "beamviz.cli", *args], cwd=tmp_path,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, encoding="utf-8")
    wait_for(ck, proc)
    os.killpg(proc.pid, signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 130, err
    assert "Traceback" not in err, err
    pixels, meta = read_exr(exr)
    passes = int(meta["passes"])
    assert meta["complete"] == "no" and passes >= 2
    saved = Checkpoint.load(ck)
    assert saved.passes == passes
    assert np.array_equal(pixels, (saved.total / passes).astype(np.float32))

    total = str(passes + 3)
    resumed, straight = tmp_path / "resumed.exr", tmp_path / "straight.exr"
    assert cli.main(render_args(resumed, "--passes", total, "--resume", str(ck),
                                "--workers", "1")) == 0
    assert cli.main(render_args(straight, "--passes", total)) == 0
    (a, meta_a), (b, meta_b) = read_exr(resumed), read_exr(straight)
    assert meta_a == meta_b and (meta_a["passes"], meta_a["complete"]) == (total, "yes")
    assert np.array_equal(a, b), float(np.abs(a - b).max())


def test_passes_kept_ahead_of_a_gap_are_resumed_not_rendered_again(
        ray_session, tmp_path: Path, capsys) -> None:
    from beamviz.cluster import PassRangeWorker

    # A checkpoint as a stop leaves it when pass 3 was lost: passes 1-2 merged, 5-6 ahead.
    scene = tiny_scene()
    worker = PassRangeWorker(scene, "cpu", "bb1d")  # in this process: the sums alone
    head, ahead = worker.render_range(1, 2), worker.render_range(5, 6)
    ck = tmp_path / "gap.ck.npz"
    Checkpoint(head.total, 2, head.radius, scene_hash(scene, "cpu"),
               (AheadRange(5, 6, ahead.total, ahead.radius),)).save(ck)
    assert Checkpoint.load(ck).ahead[0].first == 5

    straight = tmp_path / "straight.exr"
    assert cli.main(render_args(straight, "--passes", "8")) == 0
    for name, flags in (("workers", ["--workers", "2"]), ("one", [])):
        capsys.readouterr()
        out = tmp_path / f"{name}.exr"
        assert cli.main(render_args(out, "--passes", "8", "--resume", str(ck), *flags)) == 0
        err = capsys.readouterr().err
        # Workers render passes 3-4 and 7-8; one process reads 1-2 alone and renders 3-8.
        rendered = 4 if flags else 6
        assert f"({rendered * 500} light paths)" in err, err
        assert np.array_equal(read_exr(out)[0], read_exr(straight)[0]), name


@pytest.mark.parametrize("flag", [["--workers", "2"], ["--cluster", "auto"]],
                         ids=lambda f: f[0].lstrip("-"))
def test_without_ray_the_flags_exit_2_naming_the_extra(
        flag: list[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    out = tmp_path / "img.exr"
    rc = cli.main(render_args(out, "--passes", "1", *flag))
    err = capsys.readouterr().err
    assert rc == 2
    assert err == (f"beamviz: error: {flag[0]}: needs Ray, which is not installed "
                   "(pip install 'beamviz[cluster]')\n")
    assert not out.exists()


def test_help_says_which_commands_stay_local() -> None:
    commands = cli.build_parser()._subparsers._group_actions[0]
    listed = {action.dest: action.help for action in commands._choices_actions}
    for name in ("view", "converge", "reference"):
        assert cli.LOCAL_ONLY in listed[name], name
    assert "--workers" in commands.choices["render"].format_help()
