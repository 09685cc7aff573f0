"""The browser replay, checked in a real headless Chromium.

The HTML is opened from ``file://`` with the network blocked; ``#t=<s>`` pauses it at a chosen
trajectory time, so screenshots are deterministic. Expected image regions come from the replay's
own camera model (:meth:`SagittalCamera.project`) applied to the model's path points and joint
centres, so a pass means: the page draws, the camera looks at the sagittal plane with +x to the
right, and each muscle shows its activation colour where the model says it is.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

import musclesim as ms
from musclesim.cli import main
from musclesim.results import io, replay

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium is not installed (Debian: apt-get install chromium; "
    ".ci/run installs it)")
W, H = 600, 800
EXTENSORS = ("SOL", "GAS", "VAS", "GMAX")


def screenshot(url: str, out: Path, *, offline: bool = True) -> np.ndarray:
    """Render ``url`` in headless Chromium (software WebGL) and return the RGB image (H, W, 3)."""

    def command(profile: Path) -> list[str]:
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={profile}", f"--screenshot={out}", f"--window-size={W},{H}",
               "--virtual-time-budget=3000"]
        if offline:  # anything fetched from the network would fail
            cmd += ["--proxy-server=http://127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND"]
        return [*cmd, url]

    said = ""
    for attempt in range(3):  # headless Chromium now and then hangs on a live page (seen once
        # in five suite runs, 2026-12-16, on the meshcat server case): again, a fresh profile
        try:
            run = subprocess.run(command(out.parent / f"{out.stem}-profile{attempt}"),
                                 capture_output=True, text=True, timeout=60)
        except subprocess.TimeoutExpired as exc:
            said = f"(attempt {attempt + 1} timed out after 60 s) {str(exc.stderr)[-1500:]}"
            continue
        said = run.stderr[-2000:]
        if out.is_file():
            break
    assert out.is_file(), f"no screenshot; chromium said:\n{said}"
    return imread(out)[..., :3]


# --- colour classes (lit by meshcat's lights, so by channel dominance, not exact values) -------
def is_blue(px):
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (b > 0.5) & (b - r > 0.35) & (b - g > 0.35)


def is_red(px):
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (r > 0.5) & (r - g > 0.35) & (r - b > 0.35)


def is_bone(px):  # URDF shank/thigh rgba 0.80 0.75 0.65
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (r > 0.5) & (r - b > 0.08) & (g - b > 0.04) & (abs(r - g) < 0.12)


def is_trunk(px):  # URDF hat rgba 0.70 0.72 0.80
    r, g, b = px[..., 0], px[..., 1], px[..., 2]
    return (b > 0.5) & (b - r > 0.05) & (b - r < 0.3) & (abs(r - g) < 0.08)


def hits(img, uv, cls, half=2) -> np.ndarray:
    """For each pixel position, whether its (2·half+1)² neighbourhood has a pixel of ``cls``."""
    out = []
    for u, v in np.round(uv).astype(int):
        patch = img[max(v - half, 0):v + half + 1, max(u - half, 0):u + half + 1]
        out.append(bool(cls(patch).any()))
    return np.array(out)


# --- fixtures ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model() -> ms.Model:
    return ms.load_model()


@pytest.fixture(scope="module")
def traj(model):
    """Everything off for 0.15 s, then the extensors on, until lift-off (about 0.22 s)."""
    ext = np.array([n.split("/")[1] in EXTENSORS for n in model.control_names])
    return ms.simulate(model, model.standing_state(),
                       lambda t: np.where(ext & (t >= 0.15), 1.0, 0.02), t_final=0.6)


@pytest.fixture(scope="module")
def scene(model, traj):
    return replay.build_replay(model, traj)


@pytest.fixture(scope="module")
def html(model, traj, tmp_path_factory) -> Path:
    return replay.write_html(model, traj, tmp_path_factory.mktemp("html") / "replay.html")


def muscle_samples(scene, k: int) -> dict[str, np.ndarray]:
    """World points along every drawn muscle segment at frame k, by muscle."""
    out = {}
    s = np.linspace(0.15, 0.85, 6)[:, None]
    for m, pts in scene.frames.muscles.items():
        p = pts[k] + [0.0, scene.muscle_styles[m].y, 0.0]
        out[m] = np.concatenate([p[i] + s * (p[i + 1] - p[i]) for i in range(len(p) - 1)])
    return out


def px_radius(scene, radius: float, y: float) -> float:
    """On-screen radius of a sphere/cylinder of ``radius`` m drawn at depth plane ``y``."""
    cam = scene.camera
    f = (H / 2) / np.tan(np.radians(cam.fov_deg) / 2)
    return f * radius / (cam.distance + y - cam.target[1])


def occluders(scene, k: int, muscle: str) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Screen segments (a, b, radius px) drawn in front of ``muscle`` at frame k: the nearer
    muscles, the GRF arrow and the COM marker."""
    cam, f = scene.camera, scene.frames
    me = scene.muscle_styles[muscle]
    out = []
    for m, pts in f.muscles.items():
        style = scene.muscle_styles[m]
        if style.y < me.y:  # nearer the camera (at −y)
            uv = cam.project(pts[k] + [0.0, style.y, 0.0], W, H)
            r = px_radius(scene, style.radius, style.y)
            out += [(uv[n], uv[n + 1], r) for n in range(len(uv) - 1)]
    F = np.array([f.grf[k, 0], 0.0, f.grf[k, 1]])
    tip = f.toe[k] + F / scene.body_weight * replay.GRF_M_PER_BODY_WEIGHT
    a, b = cam.project(np.array([f.toe[k], tip]) + [0.0, replay.GRF_Y, 0.0], W, H)
    out.append((a, b, px_radius(scene, replay.GRF_HEAD[1], replay.GRF_Y)))
    c = cam.project([f.com[k, 0], replay.COM_Y, f.com[k, 1]], W, H)[0]
    out.append((c, c, px_radius(scene, replay.COM_RADIUS, replay.COM_Y)))
    return out


def visible(uv: np.ndarray, r_self: float, occ, margin: float = 2.0) -> np.ndarray:
    """Which screen points of a shape of radius ``r_self`` px stick out of every occluder by
    more than ``margin`` px."""
    ok = np.ones(len(uv), bool)
    for a, b, r in occ:
        d = b - a
        s = np.clip(((uv - a) @ d) / max(d @ d, 1e-12), 0, 1)
        ok &= np.linalg.norm(uv - (a + s[:, None] * d), axis=1) + r_self > r + margin
    return ok


def joint_centres(scene, k: int) -> dict[str, np.ndarray]:
    return {link: M[k][:3, 3] for link, M in scene.frames.links.items()}


# --- the static HTML ---------------------------------------------------------------------------
def test_html_is_self_contained(html):
    text = html.read_text()
    viewer = replay._viewer_js()
    assert viewer in text  # meshcat's bundle inlined
    rest = text.replace(viewer, "")
    assert "<script src" not in rest and "<link" not in rest and "http" not in rest
    assert html.stat().st_size < 2_000_000


@needs_chromium
def test_browser_shows_jumper_and_activation_colours(scene, html, tmp_path):
    f = scene.frames
    k0, k1 = 0, int(np.argmin(abs(f.t - 0.2)))
    assert f.activation[k0].max() < 0.1            # all muscles near rest: blue
    a1 = dict(zip(f.muscles, f.activation[k1], strict=True))
    assert all(a1[m] > 0.9 for m in EXTENSORS)     # extensors on: red, the others blue
    assert all(a < 0.1 for m, a in a1.items() if m not in EXTENSORS)

    # the camera model: upright, facing +x (toe right of heel, head above the ankle)
    cam = scene.camera
    j = joint_centres(scene, k0)
    u = {n: cam.project(p, W, H)[0] for n, p in j.items()}
    assert u["shank"][0] < u["foot"][0]           # ankle (heel side) left of the toe hinge
    assert u["hat"][1] < u["thigh"][1] < u["shank"][1]

    imgs = {}
    for k in (k0, k1):
        img = screenshot(f"{html.as_uri()}#t={float(f.t[k])!r}", tmp_path / f"t{k}.png")
        imgs[k] = img
        jc = joint_centres(scene, k)
        # skeleton: the bones along shank (ankle → knee) and thigh (knee → hip), trunk, head
        s = np.linspace(0.1, 0.9, 9)[:, None]
        for a, b in (("shank", "thigh"), ("thigh", "hat")):
            uv = cam.project(jc[a] + s * (jc[b] - jc[a]), W, H)
            assert hits(img, uv, is_bone, half=4).mean() >= 0.5, f"{a} bone not drawn at t{k}"
        M = scene.frames.links["hat"][k]
        for z in (0.26, 0.64):  # trunk centre, head centre (URDF visual origins)
            uv = cam.project((M @ [0.0, 0.0, z, 1.0])[:3], W, H)
            assert hits(img, uv, is_trunk).all(), f"trunk/head not drawn at z={z}, t{k}"
        # muscles: each in its colour where the model puts it (and nothing is drawn over it)
        for m, pts in muscle_samples(scene, k).items():
            want = is_red if (k == k1 and m in EXTENSORS) else is_blue
            uv = cam.project(pts, W, H)
            style = scene.muscle_styles[m]
            r = px_radius(scene, style.radius, style.y)
            seen = visible(uv, r, occluders(scene, k, m))
            assert seen.sum() >= 3, f"{m} hidden at t={f.t[k]:.3f}"
            frac = hits(img, uv[seen], want, half=int(np.ceil(r))).mean()
            assert frac >= 0.8, f"{m} at t={f.t[k]:.3f}: only {frac:.0%} in its colour"
    # red only once the extensors are on; the two instants differ
    region = np.concatenate([cam.project(p, W, H) for p in muscle_samples(scene, k1).values()])
    (c0, r0), (c1, r1) = region.min(0).astype(int) - 20, region.max(0).astype(int) + 20
    red = {k: int(is_red(img[r0:r1, c0:c1]).sum()) for k, img in imgs.items()}
    assert red[k0] < 10 < 300 < red[k1], red
    diff = abs(imgs[k0] - imgs[k1]).max(axis=2)
    assert (diff > 0.2).sum() > 500


@needs_chromium
def test_live_server_serves_the_scene(model, traj, tmp_path):
    vis = replay.serve(model, traj)
    try:
        url = vis.url()
        assert url.startswith("http://127.0.0.1:")
        assert listening_only_on_loopback(vis.window.server_proc.pid)
        img = screenshot(url, tmp_path / "live.png", offline=False)
    finally:
        replay.stop_server(vis)
    assert is_bone(img).sum() > 1000
    assert (is_blue(img) | is_red(img)).sum() > 1000


def listening_only_on_loopback(pid: int) -> bool:
    """Every TCP socket ``pid`` listens on is bound to 127.0.0.1 (from /proc/net/tcp{,6})."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        target = os.readlink(fd)
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    bound = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # state LISTEN, one of pid's sockets
                bound.append(f[1].split(":")[0])
    return bool(bound) and all(a == "0100007F" for a in bound)  # 127.0.0.1, little-endian


# --- the command line --------------------------------------------------------------------------
def test_cli_writes_html(traj, tmp_path, capsys):
    io.write_sto(traj, tmp_path / "jump.sto")
    out = tmp_path / "out.html"
    assert main(["replay", str(tmp_path), "--html", str(out), "--speed", "0.5"]) == 0
    assert out.is_file() and "wrote" in capsys.readouterr().out
    assert '"speed": 0.5' in out.read_text()


def test_cli_folder_without_trajectory(tmp_path, capsys):
    assert main(["replay", str(tmp_path), "--html", str(tmp_path / "x.html")]) == 2  # bad input
    err = capsys.readouterr().err
    assert str(tmp_path) in err and "no trajectory" in err and "trajectories.csv" in err
    assert not (tmp_path / "x.html").exists()


def test_cli_columns_not_matching_model(traj, tmp_path, capsys):
    path = io.write_csv(traj, tmp_path / "trajectories.csv")
    lines = path.read_text().splitlines()
    keep = [i for i, c in enumerate(lines[0].split(",")) if not c.startswith("activation/")]
    path.write_text("\n".join(",".join(line.split(",")[i] for i in keep) for line in lines))
    assert main(["replay", str(tmp_path), "--html", str(tmp_path / "x.html")]) == 2  # bad input
    err = capsys.readouterr().err
    assert str(path) in err and "'activation/SOL'" in err and "missing" in err
