"""``atap demo``: one seeded episode with a progress printout, a JSON result and a PNG report."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from atap.geometry.camera import project_to_pixels

HYP_COLORS = ("tab:red", "tab:blue", "tab:orange", "tab:purple", "tab:brown")


def _project(ax, obs, points, color, label, s=2):
    if points is None or len(points) == 0:
        return
    pix, _, inside = project_to_pixels(points, obs.K, obs.T_base_cam, obs.shape)
    ax.scatter(pix[inside, 1], pix[inside, 0], s=s, c=color, alpha=0.6, label=label)


def _view_panel(ax, obs, hyps, title):
    ax.imshow(obs.rgb)
    for k, h in enumerate(hyps):
        _project(ax, obs, h.affordance, HYP_COLORS[k % len(HYP_COLORS)], f"A^({k + 1}) w={h.w:.2f}")
    ax.set_title(title, fontsize=9)
    ax.axis("off")
    if hyps:
        ax.legend(fontsize=7, loc="lower right", markerscale=4)


def save_report(result, snapshots: list, world, scene, out_png: str) -> None:
    """The demo figure from the session's step snapshots (:mod:`atap.episode.snapshot`): initial and
    last views with the affordance hypotheses, the cloud with hypotheses and verified points, the
    view-score sphere of the last view step, and the executed grasp (third-person render)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from atap.eval.scene_report import third_person_pose

    last = snapshots[-1] if snapshots else None
    hyps = last.hypotheses if last is not None else []
    fig = plt.figure(figsize=(20, 8))
    if last is not None:
        _view_panel(fig.add_subplot(2, 4, 1), snapshots[0].observation, hyps, "initial view (final hypotheses projected)")
        _view_panel(fig.add_subplot(2, 4, 2), last.observation, hyps, f"last chosen view (t={last.t})")
    ax = fig.add_subplot(2, 4, 3, projection="3d")
    if last is not None:
        P = last.target_points
        ax.scatter(P[:, 0], P[:, 1], P[:, 2], s=1, c="0.5", alpha=0.4, label="observed target")
        for k, h in enumerate(hyps):
            A = h.affordance
            ax.scatter(A[:, 0], A[:, 1], A[:, 2], s=1, c=HYP_COLORS[k % len(HYP_COLORS)], alpha=0.3, label=f"A^({k + 1})")
        if hyps and hyps[last.k_star].verified.any():
            V = hyps[last.k_star].affordance[hyps[last.k_star].verified]
            ax.scatter(V[:, 0], V[:, 1], V[:, 2], s=3, c="tab:green", label="verified A_ver")
        g = result.grasp.get("T_base_grasp")
        if g is not None:
            c = np.array(g)[:3, 3]
            ax.scatter([c[0]], [c[1]], [c[2]], s=60, c="k", marker="x", label="grasp centre")
        ax.legend(fontsize=7)
    ax.set_title("target cloud, hypotheses, verified points", fontsize=9)
    ax = fig.add_subplot(2, 4, 4, projection="3d")
    scored = [s for s in snapshots if s.views is not None and s.views.chosen is not None]
    if scored:
        snap, views = scored[-1], scored[-1].views
        pos = views.candidates[:, :3, 3]
        ax.scatter(pos[:, 0], pos[:, 1], pos[:, 2], s=8, c="0.8", label="infeasible")
        fpos = pos[views.feasible]
        sc = ax.scatter(fpos[:, 0], fpos[:, 1], fpos[:, 2], s=14, c=views.total, cmap="viridis")
        fig.colorbar(sc, ax=ax, shrink=0.6, label="ΔH + q̄ − w_c c_move")
        p = pos[views.chosen]
        ax.scatter([p[0]], [p[1]], [p[2]], s=80, c="red", marker="*", label="v*")
        ax.legend(fontsize=7)
        ax.set_title(f"view scores at the last view step (t={snap.t})", fontsize=9)
    else:
        ax.set_title("view scores: no view was scored (terminated at t=0)", fontsize=9)
    ax = fig.add_subplot(2, 4, 5)
    third = world.render(third_person_pose(world, scene.target_id))
    ax.imshow(third.rgb)
    ax.set_title(f"after execution: GS={result.gs} FGS={result.fgs} ({result.execution.get('reason', '-')})", fontsize=9)
    ax.axis("off")
    ax = fig.add_subplot(2, 4, (6, 8))
    ax.axis("off")
    lines = [f"{scene.task.task_id} seed {scene.seed}  method {result.method}  o_aff={scene.o_aff:.2f}",
             f"steps {result.steps}  GS {result.gs}  FGS {result.fgs}  failure: {result.failure_stage} ({result.failure_reason})",
             f"affordance visibility after views (GT): {result.affordance_visibility:.2f}", ""]
    for rec in result.trace:
        ws = ", ".join(f"{h['w']:.2f}" for h in rec["hypotheses"])
        view = rec.get("view") or {}
        lines.append(f"t={rec['t']}: H={rec['H_t']:.3f} r={rec['r_t']:.2f} w=[{ws}] -> {rec['decision']}"
                     + (f" ΔH={view.get('delta_H', 0):.3f} q̄={view.get('q_bar', 0):.3f} "
                        f"c={view.get('c_move', 0):.2f} feasible={rec['n_feasible']}/{rec['n_candidates']}"
                        if view else f" ({rec.get('termination')})"))
    lines += [""] + [f"note: {n}" for n in result.notes[:6]]
    ax.text(0.0, 1.0, "\n".join(lines), va="top", family="monospace", fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=80)
    plt.close(fig)


def run_demo(task: str, seed: int, out: str, method: str = "atap", instruction: str | None = None,
             rrd: str | None = None, overrides: list[str] | None = None):
    """Sample the scene, run one episode with progress printout, write result.json and report.png
    (and, with ``rrd``, a rerun recording of every step: :mod:`atap.eval.viewer`). overrides:
    ``section.field=value`` of the world (``world.backend=maniskill3``) or of the method's config."""
    from atap.episode.methods import effective_config
    from atap.episode.sim_episode import run_episode
    from atap.eval.bench import load_study_config
    from atap.sim.backends import check_backend
    from atap.sim.scenes import sample_scene

    config, sim = load_study_config(None, overrides)
    check_backend(sim.world)

    recorder, snapshots = None, []
    if rrd:
        from atap.eval.viewer import RerunRecorder

        recorder = RerunRecorder(rrd, name=f"{task}-{seed}-{method}")
    outdir = Path(out)
    outdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(f"[atap demo] sampling scene {task} seed {seed} ...", flush=True)
    world, scene = sample_scene(task, seed, sim.world, sim.scene, exec_cfg=sim.execution)
    print(f"[atap demo] scene ready in {time.perf_counter() - t0:.1f}s: o_aff={scene.o_aff:.2f} ({scene.o_aff_bin}), "
          f"{len(scene.clutter_ids)} clutter objects", flush=True)
    try:
        if recorder is not None:
            recorder.log_ground_truth(world, scene)
        t_episode = time.perf_counter()
        result = run_episode(world, scene, method, config=effective_config(method, config), instruction=instruction,
                             exec_cfg=sim.execution,
                             progress=lambda msg: print(f"[atap demo] {msg}", flush=True),
                             observers=[snapshots.append] + ([recorder] if recorder is not None else []))
        t_episode = time.perf_counter() - t_episode
        print(f"[atap demo] {result.steps} views, grasp: {result.grasp.get('affordance_source')} affordance, "
              f"Q={result.grasp.get('Q', 0):.3f} -> GS={result.gs} FGS={result.fgs} "
              f"({result.execution.get('reason', result.failure_reason)})", flush=True)
        with open(outdir / "result.json", "w") as f:
            json.dump(result.to_dict(), f, indent=1, default=str)
        save_report(result, snapshots, world, scene, str(outdir / "report.png"))
        timing = f"episode {t_episode:.1f}s, {time.perf_counter() - t0:.1f}s total"
        if recorder is not None:
            recorder.log_outcome(result)
            recorder.close()
            timing += (f"; rerun logging {recorder.seconds:.2f}s over {recorder.n_steps} steps "
                       f"({100 * recorder.seconds / max(t_episode, 1e-9):.1f}% of the episode) -> {rrd}")
        print(f"[atap demo] wrote {outdir / 'report.png'} and {outdir / 'result.json'} ({timing})", flush=True)
        return result
    finally:
        if recorder is not None:
            recorder.close()
        world.close()
