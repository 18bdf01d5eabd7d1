"""The bench: metrics, Pareto front, report files (on a tiny synthetic scene)."""

import csv
import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import make_camera, textured, trace_planes
from ssaopost_cli.main import cli

from ssaopost.io.exr import write_channels
from ssaopost.measure import bench
from ssaopost.settings import AOSettings


@pytest.fixture
def scene_dir(tmp_path):
    cam = make_camera(48, 32, 60.0)
    depth, normals = trace_planes(cam, [((0, 0, -3.0), (1, 0, 1)), ((0, 0, -3.0), (-1, 0, 1))])
    color = textured(32, 48)
    ao = np.clip(0.5 + np.abs(np.arange(48) - 23.5) / 48, 0, 1)[None, :].repeat(32, 0)
    ch = {c: color[..., k] for k, c in enumerate("RGBA")}
    ch.update({"Z": depth, "N.X": normals[..., 0], "N.Y": normals[..., 1], "N.Z": normals[..., 2],
               "AO": ao.astype(np.float32)})
    write_channels(tmp_path / "v_pinhole.exr", ch)
    write_channels(tmp_path / "v_dof.exr", {c: color[..., k] for k, c in enumerate("RGBA")})
    meta = {"camera": {"focal_length_mm": cam.focal_length_mm, "sensor_width_mm": 36.0,
                       "focal_length_px": cam.f_px},
            "dof": {"fstop": 2.0, "focus_distance_m": 2.5}, "ao_distance_m": 0.5,
            "noise_floor": {"ao_pass": {"per_render_sigma_estimate": 0.01}}}
    (tmp_path / "v.json").write_text(json.dumps(meta))
    return tmp_path


def test_error_stats_and_xpsnr():
    truth = np.zeros(1000)
    est = np.full(1000, 0.1)
    s = bench.error_stats(est, truth, sigma=0.0)
    assert s["rmse"] == pytest.approx(0.1) and s["bias"] == pytest.approx(0.1)
    assert s["psnr"] == pytest.approx(20.0)
    s = bench.error_stats(est, truth, sigma=0.06)
    assert s["xpsnr"] == pytest.approx(-10 * np.log10(0.01 - 0.0036))
    assert bench.error_stats(truth, truth, 0.0)["psnr"] == bench.PSNR_CAP_DB


def test_score_mask_drops_sky_band_and_depth_jumps():
    d = np.full((20, 20), 2.0, np.float32)
    d[:, :5] = np.inf
    d[10:, 12:] = 4.0
    m = bench.ao_score_mask(d)
    assert not m[:, :7].any()             # sky plus its 2 px band
    assert not m[9:11, 12:].any()         # 1 px around the jump
    assert m[2, 15] and m[15, 8]


def test_pareto_front():
    rows = [dict(effect="ao", scene="s", seconds_per_megapixel=t, rmse=e) for t, e in
            [(1, 0.5), (2, 0.3), (3, 0.4), (4, 0.1)]]
    bench.pareto(rows)
    assert [r["pareto"] for r in rows] == [True, True, False, True]


def test_run_bench_rows_and_reports(scene_dir, tmp_path):
    points = [bench.Point("ao", "hemisphere", "8spp", AOSettings(method="hemisphere", samples=8)),
              bench.Point("dof", "gather", "stride2", ("gather", 2))]
    rows = bench.run_bench([scene_dir], repeats=1, hd=False, points=points)
    methods = {(r["effect"], r["method"]) for r in rows}
    assert methods == {("ao", "hemisphere"), ("dof", "gather"), ("ao", "none"), ("dof", "none")}
    for r in rows:
        assert r["rmse"] >= 0 and r["seconds_per_megapixel"] >= 0 and "pareto" in r
    bench.write_csv(rows, tmp_path / "b.csv")
    with open(tmp_path / "b.csv") as fh:
        got = list(csv.DictReader(fh))
    assert {"effect", "method", "quality", "scene", "seconds_per_megapixel", "rmse", "psnr"} <= set(got[0])
    assert "| ao | hemisphere | 8spp | v |" in bench.markdown_table(rows)


def test_every_method_has_four_quality_points():
    pts = bench.method_points()
    for method in {p.method for p in pts}:
        assert len([p for p in pts if p.method == method]) >= 4, method


def test_bench_cli(scene_dir, tmp_path, monkeypatch):
    # only the fast baseline points and tiny lens-character scenes, to keep the test short
    from ssaopost.measure import lens_bench

    monkeypatch.setattr(lens_bench, "GENERATED_SIZE", (48, 27))
    monkeypatch.setattr(lens_bench, "GENERATED_DOF_RAYS", 4)
    monkeypatch.setattr(bench, "method_points", lambda: [
        bench.Point("ao", "hemisphere", "8spp", AOSettings(method="hemisphere", samples=8)),
        bench.Point("dof", "gather", "stride4", ("gather", 4))])
    out = tmp_path / "report"
    r = CliRunner().invoke(cli, ["bench", str(scene_dir), "-o", str(out), "--quick", "--no-hd"])
    assert r.exit_code == 0, r.output
    assert (out / "bench.md").exists() and (out / "bench.csv").exists()
    md = (out / "bench.md").read_text()
    assert "hemisphere" in md and "Lens DOF cost against blur" in md
    assert "## Lens character" in md and "| ratio 2 |" in md and "| bokeh_lamps_star |" in md


def test_blur_cost_sweep(scene_dir):
    scene = bench.load_scene(scene_dir, bench.find_scenes(scene_dir)[0])
    rows = bench.blur_cost(scene, 1, sweep=(2, 8))
    assert [r["max_coc_px"] for r in rows] == [2.0, 8.0]
    for r in rows:
        assert 0 < r["seconds"] < r["seconds_with_ao"]
    table = bench.blur_cost_table(rows)
    assert table.splitlines()[0].startswith("| scene | DOF 2 px | DOF 8 px |")
    assert f"| {scene.name} |" in table


def test_lens_from_json_and_tone_mapped_scores(scene_dir):
    meta = json.loads((scene_dir / "v.json").read_text())
    meta["dof"].update({"aperture_blades": 6, "aperture_rotation_deg": 15.0})
    (scene_dir / "v.json").write_text(json.dumps(meta))
    scene = bench.load_scene(scene_dir, "v")
    assert (scene.blades, scene.blade_rotation_deg) == (6, 15.0)
    assert scene.dof_alpha is None             # an opaque film: no alpha to score
    meta["dof"]["aperture_blades"] = 0         # Cycles' 0 blades: round
    (scene_dir / "v.json").write_text(json.dumps(meta))
    assert bench.load_scene(scene_dir, "v").blades == 0
    np.testing.assert_allclose(bench.tone_map(np.array([-1.0, 0.0, 1.0, 3.0])), [0, 0, 0.5, 0.75])
    # an error of 1 on a value of 1 (tone-mapped 0.5 -> 2/3) against one of 0.1 at 0
    truth = np.ones((4, 4, 3))
    est = truth.copy()
    est[0, 0] = 2.0
    s = bench.dof_stats(est, bench.dataclasses.replace(scene, dof_truth=truth))
    assert s["psnr"] == pytest.approx(10 * np.log10(16.0))
    assert s["psnr_tm"] == pytest.approx(10 * np.log10(16.0 / (2 / 3 - 0.5) ** 2))
    assert s["alpha_psnr"] is None


def test_dof_scene_table_puts_blender_beside_the_lens():
    rows = [dict(effect="dof", method=m, quality=q, scene="s", psnr=p, psnr_tm=p + 1,
                 alpha_psnr=None) for m, q, p in
            [("lens", "base6", 40.0), ("lens", "base2", 30.0), ("blender-defocus", "-", 35.0),
             ("none", "-", 20.0)]]
    line = bench.dof_scene_table(rows).splitlines()[2]
    assert line.startswith("| s | 40.00 | 41.00 | 35.00 | 36.00 | 20.00 | 21.00 | - / - / - |")


def test_every_method_is_benched_at_four_quality_levels():
    from ssaopost.measure.bench import method_points

    counts = {}
    for p in method_points():
        counts[(p.effect, p.method)] = counts.get((p.effect, p.method), 0) + 1
    assert {k: v >= 4 for k, v in counts.items()} == {
        ("ao", "hemisphere"): True, ("ao", "gtao"): True,
        ("dof", "gather"): True, ("dof", "lens"): True}
