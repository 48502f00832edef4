"""Pictures of the arm at key instants, rendered off-screen by MuJoCo (``mujoco.Renderer``).

MuJoCo picks its OpenGL platform from ``MUJOCO_GL`` when it is imported, and a
platform that does not work may abort the process: both the probe and the rendering
run in child processes (``python -m contopt.report.render probe|render SPEC``).
:func:`probe_gl` tries ``MUJOCO_GL=egl`` (works on the CPU with Mesa), then ``osmesa``
(needs Debian's ``libosmesa6``); when neither works the report says so and has no
pictures.

Each picture is a strip: on top the arm seen from a fixed viewpoint, below the view of
the end-effector camera (``<camera name="camera">``) with the visual target's points
drawn in (red) and the desired centroid marked (+), at the same instants. Obstacle
spheres are drawn translucent, external forces that are on as purple arrows pointing at
the body's centre of mass.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: OpenGL platforms tried in this order (after an explicit ``MUJOCO_GL`` of the caller).
BACKENDS = ("egl", "osmesa")
WIDTH, HEIGHT = 320, 240


@dataclass
class GLStatus:
    """The outcome of :func:`probe_gl`: the working backend, or None and why not."""

    backend: str | None
    tried: dict[str, str]

    def describe(self) -> str:
        """One sentence for the report."""
        if self.backend:
            return f"rendered off-screen with MUJOCO_GL={self.backend}"
        why = "; ".join(f"{k}: {v}" for k, v in self.tried.items())
        return f"no OpenGL platform worked for off-screen rendering ({why})"


def _env(backend: str) -> dict[str, str]:
    env = dict(os.environ)
    env["MUJOCO_GL"] = backend
    env["PYOPENGL_PLATFORM"] = backend
    return env


def probe_gl(timeout: float = 90.0) -> GLStatus:
    """Find an OpenGL platform that renders, each tried in a child process."""
    order = list(BACKENDS)
    own = os.environ.get("MUJOCO_GL")
    if own and own not in order:
        order.insert(0, own)
    elif own:
        order.remove(own)
        order.insert(0, own)
    tried: dict[str, str] = {}
    for b in order:
        try:
            r = subprocess.run(
                [sys.executable, "-m", "contopt.report.render", "probe"],
                env=_env(b),
                capture_output=True,
                text=True,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired:
            tried[b] = f"no answer in {timeout:.0f} s"
            continue
        if r.returncode == 0 and "ok" in r.stdout:
            tried[b] = "ok"
            return GLStatus(b, tried)
        tail = (r.stderr or r.stdout).strip().splitlines()
        tried[b] = tail[-1][:160] if tail else f"exit status {r.returncode}"
    return GLStatus(None, tried)


def render_strips(
    jobs: list[dict[str, Any]], status: GLStatus, workdir: Path, timeout: float = 600.0
) -> dict[str, Any]:
    """Render ``jobs`` (see :func:`_render_all`) in a child process with the probed backend.

    Returns ``{"written": [paths], "errors": {path: message}}``; never raises.
    """
    if status.backend is None:
        return {"written": [], "errors": {j["out"]: status.describe() for j in jobs}}
    workdir.mkdir(parents=True, exist_ok=True)
    spec = workdir / "render_spec.json"
    spec.write_text(json.dumps({"jobs": jobs}))
    try:
        r = subprocess.run(
            [sys.executable, "-m", "contopt.report.render", "render", str(spec)],
            env=_env(status.backend),
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except subprocess.TimeoutExpired:
        return {
            "written": [],
            "errors": {j["out"]: f"rendering took over {timeout:.0f} s" for j in jobs},
        }
    finally:
        spec.unlink(missing_ok=True)
    try:
        return dict(json.loads(r.stdout.strip().splitlines()[-1]))
    except (ValueError, IndexError):
        msg = (r.stderr.strip().splitlines() or [f"exit status {r.returncode}"])[-1]
        return {"written": [], "errors": {j["out"]: f"renderer died: {msg[:200]}" for j in jobs}}


def key_instants(
    arrays: dict[str, np.ndarray], meta: dict[str, Any], max_n: int = 5
) -> list[tuple[int, str]]:
    """Steps worth a picture: start, events, deepest entry into the buffer, end.

    Returns ``(step index, label)`` pairs in time order, at most ``max_n``.
    """
    t = arrays["t"]
    T = t.size
    if T == 0:
        return []
    cands: list[tuple[int, str]] = [(0, "start")]
    ev = meta.get("events") or {}
    for mv in ev.get("move_target", []):
        cands.append((int(np.searchsorted(t, mv["at"])), "target moved"))
    for f in ev.get("force", []):
        cands.append((int(np.searchsorted(t, f["start"])), "force on"))
        cands.append((int(np.searchsorted(t, f["stop"])), "force off"))
    qmin = np.asarray(meta["q_min"], dtype=float)
    qmax = np.asarray(meta["q_max"], dtype=float)
    ok = np.isfinite(qmin) & np.isfinite(qmax)
    if ok.any():
        q = arrays["q"][:, ok]
        d = np.minimum(q - qmin[ok], qmax[ok] - q) / (qmax[ok] - qmin[ok])
        cands.append((int(np.argmin(d.min(axis=1))), "closest to a limit"))
    od = arrays.get("obstacle_distance")
    if od is not None and od.ndim == 2 and od.shape[1] and od.shape[0] == T:
        cands.append((int(np.argmin(od.min(axis=1))), "closest to the obstacle"))
    cands.append((T - 1, "end"))
    gap = max(1, T // 60)
    priority = {"start": 0, "end": 1, "target moved": 2, "force on": 2, "force off": 2}
    out: list[tuple[int, str]] = []
    for k, lab in sorted(((min(max(k, 0), T - 1), lab) for k, lab in cands)):
        if out and k - out[-1][0] < gap:  # nearly the same instant: keep the likelier one
            if priority.get(lab, 3) < priority.get(out[-1][1], 3):
                out[-1] = (k, lab)
            continue
        out.append((k, lab))
    if len(out) > max_n:  # keep start, end and the closest, then the earliest events
        must = {0, len(out) - 1} | {i for i, (_, lab) in enumerate(out) if lab.startswith("clos")}
        rest = [i for i in range(len(out)) if i not in must][: max_n - len(must)]
        out = [out[i] for i in sorted(must | set(rest))]
    return out


# ---------------------------------------------------------------------- child process
def _load(source: str, duration_scale: float) -> tuple[Any, Any]:
    from contopt.robot import load_robot
    from contopt.sim.scenario import load_scenario

    sc = load_scenario(source).time_scaled(duration_scale)
    return sc, load_robot(sc.robot)


def _targets(sc: Any, t: float) -> tuple[np.ndarray, Sequence[float] | None, str | None]:
    """World points of the main task's target at ``t``, the desired features, the kind."""
    main = sc.main_task
    if main is None:
        return np.zeros((0, 3)), None, None
    offset = np.zeros(3)
    for mv in sc.moves:
        if mv.at <= t + 1e-9:
            offset = np.asarray(mv.offset, dtype=float)
    if main.kind == "visual":
        pts = np.asarray(main.params["points"], dtype=float) + offset
        return pts, main.params["desired"], "visual"
    return (np.asarray(main.params["target"], dtype=float) + offset)[None, :], None, main.kind


def _spheres(sc: Any) -> list[tuple[np.ndarray, float]]:
    out = []
    for lv in sc.levels:
        for task in lv:
            if task.kind == "obstacle":
                out += [(np.asarray(c, dtype=float), float(r)) for c, r in task.params["spheres"]]
    return out


def _add_geoms(
    scene: Any,
    pts: np.ndarray,
    spheres: list[tuple[np.ndarray, float]],
    arrows: Sequence[tuple[np.ndarray, np.ndarray]] = (),
) -> None:
    """Draw the target's points (and its outline), obstacle spheres and force arrows."""
    import mujoco

    eye = np.eye(3).flatten()

    def new() -> Any:
        if scene.ngeom >= scene.maxgeom:
            return None
        g = scene.geoms[scene.ngeom]
        scene.ngeom += 1
        return g

    for c, r in spheres:
        g = new()
        if g is not None:
            mujoco.mjv_initGeom(
                g,
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([r, 0, 0]),
                c,
                eye,
                np.array([0.9, 0.3, 0.2, 0.35], dtype=np.float32),
            )
    for p in pts:
        g = new()
        if g is not None:
            mujoco.mjv_initGeom(
                g,
                mujoco.mjtGeom.mjGEOM_SPHERE,
                np.array([0.012, 0, 0]),
                p,
                eye,
                np.array([0.85, 0.05, 0.05, 1.0], dtype=np.float32),
            )
    if len(pts) >= 3:
        for a, b in zip(pts, np.roll(pts, -1, axis=0), strict=True):
            g = new()
            if g is not None:
                mujoco.mjv_initGeom(
                    g,
                    mujoco.mjtGeom.mjGEOM_CAPSULE,
                    np.zeros(3),
                    np.zeros(3),
                    eye,
                    np.array([0.85, 0.05, 0.05, 1.0], dtype=np.float32),
                )
                mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, a, b)
    for a, b in arrows:
        g = new()
        if g is not None:
            mujoco.mjv_initGeom(
                g,
                mujoco.mjtGeom.mjGEOM_ARROW,
                np.zeros(3),
                np.zeros(3),
                eye,
                np.array([0.55, 0.1, 0.75, 1.0], dtype=np.float32),
            )
            mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.012, a, b)


def _force_arrows(sc: Any, m: Any, d: Any, t: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """External forces on at ``t``: arrows ending at the body's centre of mass."""
    import mujoco

    out = []
    for f in sc.forces:
        if f.start - 1e-9 <= t < f.stop:
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f.body)
            F = np.asarray(f.force, dtype=float)
            norm = float(np.linalg.norm(F))
            if bid < 0 or norm == 0:
                continue
            tip = d.xipos[bid].copy()
            out.append((tip - 0.25 * F / norm, tip))
    return out


def _render_all(jobs: list[dict[str, Any]]) -> dict[str, Any]:
    """Render each job: ``{"source", "duration_scale", "frames": [{"q", "t", "label"}],
    "out", "title"}``; write a PNG strip per job."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    written: list[str] = []
    errors: dict[str, str] = {}
    for job in jobs:
        try:
            sc, robot = _load(job["source"], job.get("duration_scale", 1.0))
            m = robot.mj_model
            d = mujoco.MjData(m)
            renderer = mujoco.Renderer(m, HEIGHT, WIDTH)
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            frames = job["frames"]
            pts_all = []
            for fr in frames:  # frame the arm and the target over every instant
                d.qpos[: robot.n] = fr["q"]
                mujoco.mj_forward(m, d)
                pts_all.append(d.xpos[1:].copy())
                pts_all.append(_targets(sc, fr["t"])[0])
            cloud = np.vstack(pts_all)
            lo, hi = cloud.min(axis=0), cloud.max(axis=0)
            cam.lookat[:] = 0.5 * (lo + hi)
            cam.distance = max(1.0, 1.5 * float(np.linalg.norm(hi - lo)))
            cam.azimuth = 135.0
            cam.elevation = -18.0
            has_camera = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "camera") >= 0
            cam_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "camera")
            fovy = float(m.cam_fovy[cam_id]) if has_camera else 60.0
            spheres = _spheres(sc)
            has_camera = has_camera and sc.main_task is not None and sc.main_task.kind == "visual"
            rows = 2 if has_camera else 1
            fig, axes = plt.subplots(
                rows, len(frames), figsize=(2.3 * len(frames), 1.9 * rows), squeeze=False
            )
            for k, fr in enumerate(frames):
                d.qpos[: robot.n] = fr["q"]
                mujoco.mj_forward(m, d)
                pts, desired, kind = _targets(sc, fr["t"])
                renderer.update_scene(d, camera=cam)
                _add_geoms(renderer.scene, pts, spheres, _force_arrows(sc, m, d, fr["t"]))
                axes[0, k].imshow(renderer.render())
                axes[0, k].set_title(f"t = {fr['t']:.2f} s\n{fr['label']}", fontsize=7)
                if has_camera:
                    renderer.update_scene(d, camera="camera")
                    _add_geoms(renderer.scene, pts, spheres)
                    axes[1, k].imshow(renderer.render())
                    if kind == "visual" and desired is not None:
                        f = (HEIGHT / 2) / np.tan(np.deg2rad(fovy) / 2)
                        u = WIDTH / 2 + f * desired[0]
                        v = HEIGHT / 2 + f * desired[1]
                        axes[1, k].plot([u], [v], "+", color="lime", ms=10, mew=1.5)
            for ax in axes.ravel():
                ax.set_xticks([])
                ax.set_yticks([])
            axes[0, 0].set_ylabel("scene", fontsize=7)
            if has_camera:
                axes[1, 0].set_ylabel("end-effector camera", fontsize=7)
            fig.suptitle(job.get("title", ""), fontsize=8)
            fig.tight_layout(rect=(0, 0, 1, 0.95), pad=0.3)
            out = Path(job["out"])
            out.parent.mkdir(parents=True, exist_ok=True)
            tmp = out.with_name(out.stem + ".tmp.png")
            fig.savefig(tmp, dpi=job.get("dpi", 80))
            plt.close(fig)
            tmp.replace(out)
            renderer.close()
            written.append(str(out))
        except Exception as exc:  # noqa: BLE001 - one failed picture does not stop the others
            errors[job["out"]] = f"{type(exc).__name__}: {exc}"
    return {"written": written, "errors": errors}


def _probe() -> None:
    import mujoco

    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='sphere' size='0.1'/></worldbody></mujoco>"
    )
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    r = mujoco.Renderer(m, 32, 32)
    r.update_scene(d)
    img = r.render()
    r.close()
    if img.shape != (32, 32, 3):
        raise RuntimeError(f"unexpected image shape {img.shape}")
    print("ok")


def main(argv: Sequence[str]) -> int:
    """Entry point of the child process: ``probe`` or ``render SPEC.json``."""
    if argv and argv[0] == "probe":
        _probe()
        return 0
    if len(argv) == 2 and argv[0] == "render":
        jobs = json.loads(Path(argv[1]).read_text())["jobs"]
        print(json.dumps(_render_all(jobs)))
        return 0
    print("usage: python -m contopt.report.render probe | render SPEC.json", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
