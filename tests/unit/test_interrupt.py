"""Real signals to real `beamviz render` subprocesses; checkpoints, resume and safe outputs.

A render stopped by SIGINT or SIGTERM exits 128 + signal, leaves a valid EXR marked
``complete = no`` holding the passes done, and its checkpoint resumes to an image bit-identical
to an uninterrupted render. A checkpoint from other settings, or a damaged one, is refused
with exit 2 and one line; an existing output is only ever replaced by a complete file; an
impossible memory request is refused before anything starts.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from beamviz.checkpoint import Checkpoint
from beamviz.errors import BeamvizInputError
from beamviz.output.exr import read_exr
from tests.unit.test_cli_errors import SPOTLIGHT_FOG, TINY, assert_clean_error, run_cli

# Films small enough that a pass takes tens of milliseconds on either backend; the pass count
# is far more than a test waits for, so every render here stops only when it is signalled.
GPU_FILM = ["--width", "48", "--height", "48", "--beams-per-pass", "3000"]
CPU_FILM = ["--width", "16", "--height", "16", "--beams-per-pass", "500", "--backend", "cpu"]
ENDLESS = "100000"
WAIT_S = 60
RESUMED_EXTRA = 3


def start_render(*args: str | Path, cwd: Path) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONIOENCODING": "utf-8", "PYTHONUTF8": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "beamviz.cli", "render", *map(str, args)], cwd=cwd, env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, encoding="utf-8",
    )


def wait_for(path: Path, proc: subprocess.Popen[str]) -> None:
    """Poll until `path` exists (the render is inside its pass loop, handlers installed)."""
    deadline = time.monotonic() + WAIT_S
    while not path.exists():
        if proc.poll() is not None:
            _, err = proc.communicate()
            pytest.fail(f"render ended (rc {proc.returncode}) before writing {path}:\n{err}")
        if time.monotonic() > deadline:
            proc.kill()
            proc.communicate()
            pytest.fail(f"no {path} after {WAIT_S} s")
        time.sleep(0.005)


def finish(proc: subprocess.Popen[str]) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=WAIT_S)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        pytest.fail(f"render did not stop within {WAIT_S} s of the signal:\n{err}")
    return proc.returncode, err


def assert_no_partials(folder: Path) -> None:
    partial = sorted(p.name for p in folder.iterdir() if ".partial" in p.name)
    assert partial == [], partial


def interrupt(work: Path, sig: signal.Signals, film: list[str]) -> tuple[Path, Path, int]:
    """Start an endless render, signal it once its first checkpoint exists; check the stop.
    Returns (exr, checkpoint, passes held)."""
    out = work / "out"
    out.mkdir()
    exr, ck = out / "stopped.exr", out / "stopped.ck.npz"
    proc = start_render(SPOTLIGHT_FOG, "-o", exr, *film, "--passes", ENDLESS, "--checkpoint", ck,
                        "--checkpoint-every", "2", "--quiet", cwd=work)
    wait_for(ck, proc)
    proc.send_signal(sig)
    rc, err = finish(proc)
    assert rc == 128 + sig, (rc, err)
    assert "Traceback" not in err, err
    pixels, meta = read_exr(exr)
    passes = int(meta["passes"])
    assert passes >= 2  # the first checkpoint came after pass 2
    assert meta["complete"] == "no"
    assert f"interrupted; {exr} holds {passes} passes" in err
    assert pixels.shape == (int(film[3]), int(film[1]), 3)
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0
    saved = Checkpoint.load(ck)  # the stop saved the last passes too
    assert saved.passes == passes
    assert np.array_equal(pixels, (saved.total / passes).astype(np.float32))
    assert_no_partials(out)
    return exr, ck, passes


def resume_equals_uninterrupted(work: Path, ck: Path, passes: int, film: list[str]) -> None:
    total = str(passes + RESUMED_EXTRA)
    resumed, straight = work / "out" / "resumed.exr", work / "out" / "straight.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", resumed, *film, "--passes", total,
                   "--resume", ck, "--quiet", cwd=work)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", straight, *film, "--passes", total, "--quiet",
                   cwd=work)
    assert proc.returncode == 0, proc.stderr
    (a, meta_a), (b, meta_b) = read_exr(resumed), read_exr(straight)
    assert meta_a == meta_b and meta_a["passes"] == total and meta_a["complete"] == "yes"
    assert np.array_equal(a, b), float(np.abs(a - b).max())
    assert_no_partials(work / "out")


def test_sigint_keeps_the_passes_and_resumes_bit_identically_on_gpu(tmp_path: Path) -> None:
    _, ck, passes = interrupt(tmp_path, signal.SIGINT, GPU_FILM)
    resume_equals_uninterrupted(tmp_path, ck, passes, GPU_FILM)


def test_sigterm_keeps_the_passes_and_resumes_bit_identically_on_cpu(tmp_path: Path) -> None:
    _, ck, passes = interrupt(tmp_path, signal.SIGTERM, CPU_FILM)
    resume_equals_uninterrupted(tmp_path, ck, passes, CPU_FILM)


def test_second_sigint_drops_the_pass_in_flight(tmp_path: Path) -> None:
    # CPU passes of about a second (this film and beam count on one core), so both signals
    # land in pass 2: the first asks to stop after it, the second drops it.
    film = ["--width", "48", "--height", "48", "--beams-per-pass", "4000", "--backend", "cpu"]
    exr, ck = tmp_path / "img.exr", tmp_path / "img.ck.npz"
    proc = start_render(SPOTLIGHT_FOG, "-o", exr, *film, "--passes", ENDLESS, "--checkpoint", ck,
                        "--checkpoint-every", "1", "--quiet", cwd=tmp_path)
    wait_for(ck, proc)  # pass 1 is saved; pass 2 is running
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    rc, err = finish(proc)
    assert rc == 130, (rc, err)
    assert "Traceback" not in err, err
    pixels, meta = read_exr(exr)
    assert (meta["complete"], meta["passes"]) == ("no", "1")
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0
    assert Checkpoint.load(ck).passes == 1
    assert_no_partials(tmp_path)


def test_second_sigint_during_the_final_write_still_writes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # In-process and deterministic: the first SIGINT comes after pass 1, the second while
    # the EXR is being written (a large film's write takes seconds, so a user can do this).
    import beamviz.output.exr
    from beamviz import cli
    from beamviz.render import Renderer

    real_accumulate, real_write_exr = Renderer.accumulate, beamviz.output.exr.write_exr

    def accumulate(self, *args):
        image = real_accumulate(self, *args)
        os.kill(os.getpid(), signal.SIGINT)
        return image

    def write_exr(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)
        return real_write_exr(*args, **kwargs)

    monkeypatch.setattr(Renderer, "accumulate", accumulate)
    monkeypatch.setattr(beamviz.output.exr, "write_exr", write_exr)
    exr = tmp_path / "img.exr"
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        rc = cli.main(["render", str(SPOTLIGHT_FOG), "-o", str(exr), *TINY, "--passes", "5",
                       "--backend", "cpu"])
    except KeyboardInterrupt:
        rc = None
    finally:
        signal.signal(signal.SIGINT, previous)
    assert rc == 130
    assert read_exr(exr)[1]["passes"] == "1"


# ---------------------------------------------------------------------------------------------
# Resume refusals


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint of one TINY pass on the default backend."""
    work = tmp_path_factory.mktemp("ck")
    ck = work / "tiny.ck.npz"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", work / "tiny.exr", *TINY, "--checkpoint", ck,
                   cwd=work)
    assert proc.returncode == 0, proc.stderr
    return ck


@pytest.mark.parametrize("change", [
    ["--seed", "2"], ["--width", "9"], ["--beams-per-pass", "51"], ["--backend", "cpu"],
], ids=lambda c: c[0].lstrip("-"))
def test_resume_with_other_settings_is_refused(tiny_checkpoint: Path, tmp_path: Path,
                                               change: list[str]) -> None:
    out = tmp_path / "img.exr"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", out, *TINY, "--passes", "3", *change,
                   "--resume", tiny_checkpoint, cwd=tmp_path)
    assert_clean_error(proc, f"{tiny_checkpoint}: checkpoint is from another scene")
    assert not out.exists()


def test_random_bytes_checkpoint_is_refused(tmp_path: Path) -> None:
    ck = tmp_path / "garbage.npz"
    ck.write_bytes(random.Random(0).randbytes(4096))
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", tmp_path / "img.exr", *TINY, "--resume", ck,
                   cwd=tmp_path)
    assert_clean_error(proc, f"{ck}: not a beamviz checkpoint")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["garbage.npz"]


def test_missing_checkpoint_is_refused(tmp_path: Path) -> None:
    ck = tmp_path / "absent.npz"
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", tmp_path / "img.exr", *TINY, "--resume", ck,
                   cwd=tmp_path)
    assert_clean_error(proc, f"{ck}: checkpoint file not found")


def _damage(kind: str, source: Path, path: Path) -> None:
    good = source.read_bytes()
    if kind == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "bit-flip":  # inside the sum's data: the zip CRC no longer matches
        data = bytearray(good)
        data[len(data) // 2] ^= 0x40
        path.write_bytes(bytes(data))
    elif kind == "zip-magic":
        path.write_bytes(b"PK\x03\x04" + random.Random(1).randbytes(4096))
    elif kind == "plain-npy":
        with open(path, "wb") as f:
            np.save(f, np.zeros((8, 8, 3)))
    elif kind == "negative-passes":  # a well-formed file with the right hash but passes < 0
        with np.load(source, allow_pickle=False) as z:
            fields = dict(z)
        fields["passes"] = np.array(-5)
        with open(path, "wb") as f:
            np.savez(f, **fields)


@pytest.mark.parametrize("kind", ["truncated", "empty", "bit-flip", "zip-magic", "plain-npy"])
def test_damaged_checkpoint_is_refused(tiny_checkpoint: Path, tmp_path: Path, kind: str) -> None:
    # In-process: the same Checkpoint.load + check_matches that `render --resume` runs.
    good = Checkpoint.load(tiny_checkpoint)
    ck = tmp_path / "damaged.npz"
    _damage(kind, tiny_checkpoint, ck)
    with pytest.raises(BeamvizInputError, match=re.escape(str(ck))):
        Checkpoint.load(ck).check_matches(ck, good.scene_hash, good.total.shape)


def test_checkpoint_with_negative_passes_is_refused(tiny_checkpoint: Path,
                                                    tmp_path: Path) -> None:
    ck = tmp_path / "tampered.npz"
    _damage("negative-passes", tiny_checkpoint, ck)
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", tmp_path / "img.exr", *TINY, "--passes", "3",
                   "--resume", ck, cwd=tmp_path)
    assert_clean_error(proc, str(ck))


# ---------------------------------------------------------------------------------------------
# Outputs are replaced only by complete files


@pytest.mark.parametrize("breakage", ["scene", "mesh"])
def test_failed_render_leaves_the_old_output_alone(tmp_path: Path, breakage: str) -> None:
    out = tmp_path / "out"
    out.mkdir()
    exr = out / "img.exr"
    exr.write_bytes(b"the previous, complete image")
    text = SPOTLIGHT_FOG.read_text(encoding="utf-8")
    if breakage == "scene":  # refused by the loader
        text = text.replace("cone_angle = 20", "cone_angle = 120")
    else:  # refused later, when the mesh is read (after the memory check)
        (tmp_path / "bad.obj").write_text("this is not a mesh\n", encoding="utf-8")
        text += '\n[[shape]]\ntype = "mesh"\nfile = "bad.obj"\n'
    scene = tmp_path / "scene.toml"
    scene.write_text(text, encoding="utf-8")
    proc = run_cli("render", scene, "-o", exr, "--png", out / "img.png", "--checkpoint",
                   out / "img.ck.npz", *TINY, cwd=tmp_path)
    assert_clean_error(proc, str(scene))
    assert exr.read_bytes() == b"the previous, complete image"
    assert sorted(p.name for p in out.iterdir()) == ["img.exr"]


def test_successful_render_replaces_the_output_by_rename(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    exr = out / "img.exr"
    exr.write_bytes(b"old")
    os.link(exr, out / "old-link.exr")  # an in-place rewrite would change this one too
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", exr, "--png", out / "img.png", "--checkpoint",
                   out / "img.ck.npz", *TINY, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (out / "old-link.exr").read_bytes() == b"old"
    assert read_exr(exr)[1]["complete"] == "yes"
    assert sorted(p.name for p in out.iterdir()) == ["img.ck.npz", "img.exr", "img.png",
                                                     "old-link.exr"]


# ---------------------------------------------------------------------------------------------
# Memory budget


def test_render_too_big_for_memory_is_refused_up_front(tmp_path: Path) -> None:
    from beamviz.budget import available_bytes

    if available_bytes() > 2**40:
        pytest.skip("this machine has more than 1 TiB available")
    start = time.monotonic()
    proc = run_cli("render", SPOTLIGHT_FOG, "-o", tmp_path / "img.exr", "--width", "16384",
                   "--height", "16384", "--beams-per-pass", "100000000", "--quiet", cwd=tmp_path)
    elapsed = time.monotonic() - start
    line = assert_clean_error(proc, "GiB", "16384×16384", "100000000 light paths")
    assert "available" in line
    assert elapsed < 10, elapsed
    assert list(tmp_path.iterdir()) == []


def test_absurd_beam_count_is_refused_cleanly() -> None:
    from beamviz.budget import check_memory
    from beamviz.scene.load import load_scene

    scene = load_scene(SPOTLIGHT_FOG)
    scene = replace(scene, render=replace(scene.render, beams_per_pass=10**400))
    with pytest.raises(BeamvizInputError, match="GiB"):
        check_memory(scene)
