"""Run Blender 5.0's compositor Defocus node on pinhole EXRs (headless bpy).

A development tool (Blender is not a dependency of ssaopost). Run with a separate venv:
    python3 -m venv /tmp/bpyenv && /tmp/bpyenv/bin/pip install bpy==5.0.1 numpy
    SCENES_DIR=<generated scenes> OUT_DIR=<output> /tmp/bpyenv/bin/python tools/blender_defocus.py \
        [--repeats 3] [--blur-max PX --tag SUFFIX] [scene ...]

Scene names: generated scenes (``ssaopost.measure.scenes``, written by ``ssaopost bench`` or
``scenes.write_scene``) in SCENES_DIR, plus the special names
`cornell` (the refscene, input = cornell_pinhole_blender.exr, blur_max 15 as in cornell.json) and
`cornell_flat` (the refscene's flat cornell_pinhole.exr, same settings) for the sanity check.

Per scene: a scene camera with the JSON's focal length / sensor width (horizontal fit) / DOF
focus distance / f-stop, resolution from the JSON; a compositor node group
Image(pinhole EXR) -> Defocus(Image=Combined, Z=Depth) -> Group Output; rendered with
bpy.ops.render.render(write_still=True) (no Render Layers node: nothing is path traced).
Timing as in refscenes/cornell.json: median of N renders of the Defocus tree minus the median of
N renders of a pass-through tree (Image -> Group Output); wall time of the render operator.
Writes out/<scene>_blender_defocus.exr (R,G,B,A half, ZIP) and out/<scene>_timing.json.
"""
import json
import math
import os
import statistics
import sys
import time

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.environ.get("OUT_DIR", os.path.join(HERE, "out"))
GEN = os.environ.get("SCENES_DIR", os.path.join(HERE, "..", "bench-gen", "scenes"))
REF = "/work/shared/refscenes"
GEN_SCENES = ["corner_contact", "grazing_floor", "fence", "depth_range", "sky_objects"]


def blender_radius_px(depth, f_m, fstop, focus_m, px_per_m):
    """Blender's Defocus radius (node_composite_defocus.cc, Potmesil & Chakravarty eq. 8)."""
    v_focus = f_m * focus_m / (focus_m - f_m)
    v_obj = f_m if math.isinf(depth) else f_m * depth / (depth - f_m)
    return abs((v_obj - v_focus) * (f_m / (fstop * v_obj))) / 2.0 * px_per_m


def scene_params(name):
    if name in ("cornell", "cornell_flat"):
        d = json.load(open(os.path.join(REF, "cornell.json")))
        src = "cornell_pinhole_blender.exr" if name == "cornell" else "cornell_pinhole.exr"
        return dict(
            image=os.path.join(REF, src),
            width=d["camera"]["resolution"][0], height=d["camera"]["resolution"][1],
            lens_mm=d["camera"]["focal_length_mm"], sensor_mm=d["camera"]["sensor_width_mm"],
            focus_m=d["dof"]["focus_distance_m"], fstop=d["blender_defocus"]["f_stop"],
            blur_max=d["blender_defocus"]["blur_max_radius_px"], blur_max_rule="cornell.json",
            max_radius_px=None)
    d = json.load(open(os.path.join(GEN, name + ".json")))
    cam, dof, chk = d["camera"], d["dof"], d["checks"]["depth"]
    width, height = cam["resolution"]
    f_m = cam["focal_length_mm"] / 1000.0
    px_per_m = width / (cam["sensor_width_mm"] / 1000.0)
    depths = [chk["depth_min"], chk["depth_max"]]
    if chk["sky_fraction"] > 0:
        depths.append(math.inf)
    # Blender's radius is monotone on each side of the focus, so its maximum over the image is at
    # the nearest or farthest depth (or infinity when there is sky).
    r_max = max(blender_radius_px(z, f_m, dof["fstop"], dof["focus_distance_m"], px_per_m)
                for z in depths)
    return dict(
        image=os.path.join(GEN, name + "_pinhole.exr"), width=width, height=height,
        lens_mm=cam["focal_length_mm"], sensor_mm=cam["sensor_width_mm"],
        focus_m=dof["focus_distance_m"], fstop=dof["fstop"],
        blur_max=float(math.ceil(r_max) + 1), blur_max_rule="ceil(max Blender radius)+1",
        max_radius_px=r_max)


def build_scene(p, out_path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    cam_data = bpy.data.cameras.new("Cam")
    cam_data.type = "PERSP"
    cam_data.lens = p["lens_mm"]
    cam_data.sensor_width = p["sensor_mm"]
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.dof.use_dof = True
    cam_data.dof.focus_object = None
    cam_data.dof.focus_distance = p["focus_m"]
    cam_data.dof.aperture_fstop = p["fstop"]
    cam_obj = bpy.data.objects.new("Cam", cam_data)
    scene.collection.objects.link(cam_obj)
    scene.camera = cam_obj

    r = scene.render
    r.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.cycles.device = "CPU"
    r.resolution_x, r.resolution_y, r.resolution_percentage = p["width"], p["height"], 100
    r.pixel_aspect_x = r.pixel_aspect_y = 1.0
    r.use_compositing = True
    r.use_sequencer = False
    r.compositor_device = "CPU"
    r.compositor_precision = "FULL"
    r.film_transparent = False
    r.use_file_extension = False
    r.filepath = out_path
    im = r.image_settings
    im.file_format = "OPEN_EXR"
    im.color_mode = "RGBA"
    im.color_depth = "16"
    im.exr_codec = "ZIP"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    return scene


def build_tree(scene, p, with_defocus):
    ng = bpy.data.node_groups.new("Comp", "CompositorNodeTree")
    ng.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
    img = bpy.data.images.load(p["image"], check_existing=True)
    img_node = ng.nodes.new("CompositorNodeImage")
    img_node.image = img
    out_node = ng.nodes.new("NodeGroupOutput")
    combined = img_node.outputs["Combined"]
    if with_defocus:
        dn = ng.nodes.new("CompositorNodeDefocus")
        dn.bokeh = "CIRCLE"
        dn.angle = 0.0
        dn.f_stop = p["fstop"]
        dn.blur_max = p["blur_max"]
        dn.use_zbuffer = True
        dn.scene = None  # use the render scene's camera
        ng.links.new(combined, dn.inputs["Image"])
        ng.links.new(img_node.outputs["Depth"], dn.inputs["Z"])
        ng.links.new(dn.outputs["Image"], out_node.inputs[0])
    else:
        ng.links.new(combined, out_node.inputs[0])
    scene.compositing_node_group = ng
    return ng


def render_times(scene, n):
    times = []
    for _ in range(n):
        # Reload the image each time so every repeat includes reading the EXR (as in the
        # refscenes timing) rather than a cached buffer.
        for im in bpy.data.images:
            if im.source == "FILE":
                im.reload()
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        times.append(time.perf_counter() - t0)
    return times


def run(name, repeats, blur_max=None, tag=""):
    p = scene_params(name)
    if blur_max is not None:
        p["blur_max"], p["blur_max_rule"] = float(blur_max), "command line"
    name_out = name + tag
    out_path = os.path.join(OUT, name_out + "_blender_defocus.exr")
    scratch_path = os.path.join(OUT, "_passthrough_tmp.exr")
    # pass-through first (writes a throwaway file), then the defocus tree (writes the result)
    scene = build_scene(p, scratch_path)
    build_tree(scene, p, with_defocus=False)
    t_pass = render_times(scene, repeats)
    scene = build_scene(p, out_path)
    build_tree(scene, p, with_defocus=True)
    t_def = render_times(scene, repeats)
    if os.path.exists(scratch_path):
        os.remove(scratch_path)
    res = dict(scene=name_out, params=p, wall_s_defocus_render_op=t_def,
               wall_s_passthrough_render_op=t_pass,
               median_defocus_s=statistics.median(t_def),
               median_passthrough_s=statistics.median(t_pass),
               defocus_node_s_estimate=statistics.median(t_def) - statistics.median(t_pass),
               threads=scene.render.threads, threads_mode=scene.render.threads_mode,
               cpu_count=os.cpu_count(), blender=bpy.app.version_string)
    with open(os.path.join(OUT, name_out + "_timing.json"), "w") as fh:
        json.dump(res, fh, indent=1)
    print(f"{name_out}: blur_max={p['blur_max']} defocus median {res['median_defocus_s']:.3f} s, "
          f"pass-through {res['median_passthrough_s']:.3f} s, node estimate "
          f"{res['defocus_node_s_estimate']:.3f} s", flush=True)


def main(argv):
    repeats = 3
    blur_max, tag = None, ""
    names = []
    it = iter(argv)
    for a in it:
        if a == "--repeats":
            repeats = int(next(it))
        elif a == "--blur-max":  # override the rule (then also give --tag)
            blur_max = float(next(it))
        elif a == "--tag":  # suffix for the output names, e.g. _bm24
            tag = next(it)
        else:
            names.append(a)
    if not names:
        names = ["cornell"] + GEN_SCENES
    os.makedirs(OUT, exist_ok=True)
    for n in names:
        run(n, repeats, blur_max, tag)


if __name__ == "__main__":
    main(sys.argv[1:])
