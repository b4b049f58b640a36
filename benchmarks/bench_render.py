"""Review renders of the built-in face: pipeline overhead over raw mi.render, scene update vs reload, frames/minute per variant, memory over a long shot."""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

# A persistent kernel cache outside the repository, set before Dr.Jit loads.
os.environ.setdefault("DRJIT_CACHE_DIR", str(Path.home() / ".cache" / "usdface" / "drjit"))

import numpy as np  # noqa: E402

from .harness import Row  # noqa: E402

FPS = 24


def _write_shot(folder: Path, frames: int) -> Path:
    """A shot of the built-in face blending through the 16 visemes, three frames each (every frame differs)."""
    from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

    from usdface.face.authoring import write_face_asset
    from usdface.face.builtin import builtin_face

    model = builtin_face()
    write_face_asset(model, folder / "face.usda")
    visemes = [target.name for target in model.targets][:16]
    layer = Sdf.Layer.CreateNew(str(folder / "shot.usda"))
    layer.timeCodesPerSecond = layer.framesPerSecond = FPS
    layer.startTimeCode, layer.endTimeCode = 0, frames - 1
    stage = Usd.Stage.Open(layer)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/Shot").GetPrim())
    stage.DefinePrim("/Shot/Face").GetReferences().AddReference("./face.usda")
    UsdSkel.BindingAPI.Apply(stage.OverridePrim("/Shot/Face/Skel")).CreateAnimationSourceRel().SetTargets([Sdf.Path("/Shot/Face/Anim")])
    anim = UsdSkel.Animation.Define(stage, "/Shot/Face/Anim")
    anim.CreateBlendShapesAttr(visemes)
    attribute = anim.CreateBlendShapeWeightsAttr()
    for frame in range(frames):
        weights = np.zeros(len(visemes), dtype=np.float32)
        step, phase = divmod(frame, 3)
        weights[step % len(visemes)] = 1.0 - phase / 3.0
        weights[(step + 1) % len(visemes)] = phase / 3.0
        attribute.Set(Vt.FloatArray.FromNumpy(weights), frame)
    layer.Save()
    return folder / "shot.usda"


def _job(shot: Path, out: Path, width: int, height: int, spp: int, variant: str, denoise: bool = False, aov_spp: int = 4):
    from usdface.render.pipeline import RenderJob

    return RenderJob(str(shot), str(out), "bench", width, height, spp, aov_spp=aov_spp, variant=variant, denoise=denoise)


def _kernel_misses(history: list[dict]) -> int:
    import drjit as dr

    return sum(1 for entry in history if entry.get("type") == dr.KernelType.JIT and not entry.get("cache_hit", True))


def _rss_mib() -> float:
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _overhead(shot: Path, out: Path, width: int, height: int, spp: int, frames: int, aov_spp: int = 4) -> list[Row]:
    """Pipeline frame time (evaluate, update, 3 passes, EXR write, bookkeeping) vs mi.render of the same scene.

    Measured as the renderer runs a shot: each frame's EXR is written on the
    background thread while the next frame renders, and the run ends when
    the last EXR is on disk. Runs of pipeline frames alternate with runs of
    raw renders so machine load affects both alike; wall-clock and process
    CPU time (every thread) are both reported, the CPU time being the
    steadier on a shared machine.
    """
    from usdface.render.denoise import denoise, denoiser_available
    from usdface.render.exr import write_exr
    from usdface.render.pipeline import FrameRenderer, frame_channels
    from usdface.render.scene import FaceScene, PartMesh

    renderer = FrameRenderer(_job(shot, out, width, height, spp, "llvm_ad_rgb", aov_spp=aov_spp))
    renderer.render(0).result()  # compiles the kernels
    timings, pipeline, raw, pipeline_cpu, raw_cpu = [], [], [], [], []
    run = 2
    for start in range(1, frames + 1, run):
        chunk = range(start, min(start + run, frames + 1))
        began, cpu = time.perf_counter(), time.process_time()
        written = []
        for frame in chunk:
            written.append(renderer.render(frame))
            timings.append(renderer.last_timings)
        for future in written:
            future.result()
        pipeline.append((time.perf_counter() - began) / len(chunk))
        pipeline_cpu.append((time.process_time() - cpu) / len(chunk))
        began, cpu = time.perf_counter(), time.process_time()
        for frame in chunk:
            renderer.scene.render_beauty(seed=frame)
        raw.append((time.perf_counter() - began) / len(chunk))
        raw_cpu.append((time.process_time() - cpu) / len(chunk))
    pipeline_s, raw_s = float(np.median(pipeline)), float(np.median(raw))
    pipeline_cpu_s, raw_cpu_s = float(np.median(pipeline_cpu)), float(np.median(raw_cpu))
    passes = renderer.scene.render(seed=frames)
    channels = frame_channels(passes, None)
    began, cpu = time.perf_counter(), time.process_time()
    write_exr(out / "write_probe.exr", channels, renderer.attributes(frames))
    write_s, write_cpu_s = time.perf_counter() - began, time.process_time() - cpu
    # A frame rendered after params.update() against a scene loaded fresh at the same points.
    points = renderer.face.points(frames)
    fresh_meshes = [PartMesh(m.name, m.part, m.triangles, points[m.name], m.base_color, m.opacity, m.vertex_opacity) for m in renderer.face.meshes]
    fresh = FaceScene(renderer.mi, fresh_meshes, _look(), renderer.view, _rig(renderer), renderer.scene.settings)
    updated = renderer.scene.render_beauty(seed=7)
    difference = float(np.abs(updated - fresh.render_beauty(seed=7)).max())
    mean = lambda name: float(np.median([getattr(t, name) for t in timings]))  # noqa: E731
    case = f"{width}x{height} {spp} spp (AOVs {aov_spp} spp), built-in face ({sum(m.triangles.shape[0] for m in renderer.face.meshes):,} tris)"
    rows = [
        Row(
            "render",
            f"pipeline vs raw mi.render, {case}",
            metrics={
                "pipeline_s": pipeline_s,
                "raw_render_s": raw_s,
                "pipeline_cpu_s": pipeline_cpu_s,
                "raw_render_cpu_s": raw_cpu_s,
                "evaluate_s": mean("evaluate"),
                "update_s": mean("update"),
                "passes_s": mean("render"),
                "exr_write_s": write_s,
                "exr_write_cpu_s": write_cpu_s,
                "update_vs_fresh_maxdiff": difference,
            },
            ratios={
                "overhead": pipeline_s / raw_s - 1.0,
                "overhead_cpu": pipeline_cpu_s / raw_cpu_s - 1.0,
                "update/raw": mean("update") / raw_s,
                "aov_id_passes/raw": mean("render") / raw_s - 1.0,
                "exr_write/raw": write_s / raw_s,
            },
            note="medians over runs of 2 frames, EXR writes overlapping the next frame as in a render; goal: overhead <= 5%",
        )
    ]
    if denoiser_available():
        beauty = passes.beauty[..., :3]
        denoise(beauty, passes.albedo, passes.normal)
        began = time.perf_counter()
        for _ in range(3):
            denoise(beauty, passes.albedo, passes.normal)
        denoise_s = (time.perf_counter() - began) / 3
        rows.append(Row("render", f"denoise (pyoidn, albedo+normal), {case}", metrics={"denoise_s": denoise_s}, ratios={"denoise/raw": denoise_s / raw_s}))
    renderer.close()
    return rows


def _look():
    from usdface.render.looks import load_look

    return load_look()


def _rig(renderer):
    from usdface.render.lights import rig_emitters

    return rig_emitters(renderer.rig, renderer.face.head(renderer.info.up_axis), renderer.mi)


def _update_vs_reload(shot: Path, out: Path, width: int, height: int, spp: int, frames: int) -> Row:
    """Per-frame cost of moving vertices through params.update() vs loading the scene again."""
    import drjit as dr

    from usdface.render.pipeline import FrameRenderer
    from usdface.render.scene import FaceScene, PartMesh

    renderer = FrameRenderer(_job(shot, out, width, height, spp, "llvm_ad_rgb"))
    scene = renderer.scene
    scene.set_points(renderer.face.points(0))
    scene.render_beauty(seed=0)
    rig = _rig(renderer)
    update_s, render_after_update, update_cpu = [], [], []
    reload_s, render_after_reload, reload_cpu = [], [], []
    update_misses = reload_misses = 0
    # Updates and reloads alternate frame by frame, so machine load affects both alike.
    with dr.scoped_set_flag(dr.JitFlag.KernelHistory):
        for frame in range(1, frames + 1):
            points = renderer.face.points(frame)
            dr.kernel_history_clear()
            began = time.perf_counter()
            scene.set_points(points)
            dr.eval()
            update_s.append(time.perf_counter() - began)
            began, cpu = time.perf_counter(), time.process_time()
            scene.render_beauty(seed=frame)
            render_after_update.append(time.perf_counter() - began)
            update_cpu.append(time.process_time() - cpu)
            update_misses += _kernel_misses(dr.kernel_history())
            meshes = [PartMesh(m.name, m.part, m.triangles, points[m.name], m.base_color, m.opacity, m.vertex_opacity) for m in renderer.face.meshes]
            dr.kernel_history_clear()
            began = time.perf_counter()
            fresh = FaceScene(renderer.mi, meshes, _look(), renderer.view, rig, scene.settings)
            reload_s.append(time.perf_counter() - began)
            began, cpu = time.perf_counter(), time.process_time()
            fresh.render_beauty(seed=frame)
            render_after_reload.append(time.perf_counter() - began)
            reload_cpu.append(time.process_time() - cpu)
            reload_misses += _kernel_misses(dr.kernel_history())
            del fresh
    renderer.close()
    per_update = float(np.mean(update_s) + np.mean(render_after_update))
    per_reload = float(np.mean(reload_s) + np.mean(render_after_reload))
    return Row(
        "render",
        f"scene update vs reload per frame, {width}x{height} {spp} spp",
        metrics={
            "update_s": float(np.mean(update_s)),
            "reload_s": float(np.mean(reload_s)),
            "render_after_update_s": float(np.mean(render_after_update)),
            "render_after_reload_s": float(np.mean(render_after_reload)),
            "render_after_update_cpu_s": float(np.median(update_cpu)),
            "render_after_reload_cpu_s": float(np.median(reload_cpu)),
            "frame_with_update_s": per_update,
            "frame_with_reload_s": per_reload,
            "kernels_compiled_update": float(update_misses),
            "kernels_compiled_reload": float(reload_misses),
        },
        ratios={"reload/update frame": per_reload / per_update, "render after update/after reload (cpu)": float(np.median(update_cpu) / np.median(reload_cpu))},
        note=f"{frames} frames after warm-up, update and reload alternating; kernels_compiled = kernels missing from Dr.Jit's in-memory cache",
    )


def _frames_per_minute(shot: Path, out: Path, quick: bool) -> list[Row]:
    from usdface import mitsuba_setup
    from usdface.render.pipeline import FrameRenderer

    rows = []
    usable = mitsuba_setup.available_variants()
    for variant in ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"):
        if variant not in usable:
            rows.append(Row("render", f"frames/minute {variant}", note="not usable on this machine"))
            continue
        frames = 2 if variant == "scalar_rgb" or quick else 5
        renderer = FrameRenderer(_job(shot, out, 256, 256, 16, variant))
        renderer.render(0).result()
        began = time.perf_counter()
        for frame in range(1, frames + 1):
            renderer.render(frame).result()
        seconds = (time.perf_counter() - began) / frames
        renderer.close()
        rows.append(Row("render", f"frames/minute {variant}, 256x256 16 spp + AOVs", metrics={"frame_s": seconds, "frames_per_minute": 60.0 / seconds}))
    return rows


def _memory(folder: Path, frames: int, reload_frames: int) -> Row:
    """Resident memory over a long shot at a tiny resolution (update path), and over reloads."""
    from usdface.render.pipeline import FrameRenderer
    from usdface.render.scene import FaceScene, PartMesh

    shot = _write_shot(folder, frames)
    renderer = FrameRenderer(_job(shot, folder / "out", 64, 64, 1, "llvm_ad_rgb", aov_spp=1))
    samples = []
    for frame in range(frames):
        renderer.render(frame).result()
        if frame % 10 == 0:
            samples.append((frame, _rss_mib()))
    renderer.close()
    steady = np.array([s for s in samples if s[0] >= frames // 4])
    slope = float(np.polyfit(steady[:, 0], steady[:, 1], 1)[0]) * 100.0
    rig = _rig(renderer)
    reload_samples = []
    for frame in range(reload_frames):
        points = renderer.face.points(frame)
        meshes = [PartMesh(m.name, m.part, m.triangles, points[m.name], m.base_color, m.opacity, m.vertex_opacity) for m in renderer.face.meshes]
        FaceScene(renderer.mi, meshes, _look(), renderer.view, rig, renderer.scene.settings).render_beauty(seed=frame)
        reload_samples.append((frame, _rss_mib()))
    reload = np.array(reload_samples[reload_frames // 4 :])
    reload_slope = float(np.polyfit(reload[:, 0], reload[:, 1], 1)[0]) * 100.0
    return Row(
        "render",
        f"resident memory over a {frames}-frame shot, 64x64 1 spp",
        metrics={"rss_start_MiB": samples[0][1], "rss_end_MiB": samples[-1][1], "MiB_per_100_frames": slope, "reload_MiB_per_100_frames": reload_slope},
        note=f"slope fitted after the first quarter; reload measured over {reload_frames} reloads (mitsuba3 #1890)",
    )


def run(quick: bool) -> list[Row]:
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        shot = _write_shot(folder, 64)
        out = folder / "out"
        if quick:
            rows += _overhead(shot, out, 256, 256, 8, 3)
            rows.append(_update_vs_reload(shot, out, 256, 256, 8, 3))
        else:
            rows += _overhead(shot, out, 512, 512, 16, 8)
            rows += _overhead(shot, out, 512, 512, 16, 8, aov_spp=1)[:1]
            rows += _overhead(shot, out, 1920, 1080, 64, 3)
            rows.append(_update_vs_reload(shot, out, 512, 512, 16, 6))
        rows += _frames_per_minute(shot, out, quick)
        long_folder = folder / "long"
        long_folder.mkdir()
        rows.append(_memory(long_folder, 60 if quick else 400, 20 if quick else 60))
    return rows
