//! `shrinkwrap batch`: statuses per file, resumable reruns, shards, timeouts and crashes.

mod common;

use glam::DVec3;
use shrinkwrap::TriMesh;
use shrinkwrap::batch::{self, BatchOptions, Row};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn shrinkwrap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shrinkwrap"))
}

fn write_off(path: &Path, mesh: &TriMesh) {
    let mut s = format!("OFF\n{} {} 0\n", mesh.positions.len(), mesh.faces.len());
    for p in &mesh.positions {
        s += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    for f in &mesh.faces {
        s += &format!("3 {} {} {}\n", f[0], f[1], f[2]);
    }
    std::fs::write(path, s).unwrap();
}

/// Good shapes in three formats (one extension in capitals, one in a subfolder), a garbage
/// file, an open mesh, plus files that are no meshes or are hidden (left out).
fn dataset(dir: &Path) {
    std::fs::create_dir_all(dir.join("sub/deeper")).unwrap();
    std::fs::create_dir_all(dir.join(".hidden")).unwrap();
    let io = shrinkwrap::mesh::io::write_mesh;
    io(
        &dir.join("ellipsoid.obj"),
        &shrinkwrap::shapes::ellipsoid(DVec3::new(1.5, 1.0, 0.7), 2),
    )
    .unwrap();
    io(
        &dir.join("sub/deeper/sphere.ply"),
        &shrinkwrap::shapes::icosphere(2),
    )
    .unwrap();
    write_off(
        &dir.join("sub/ELLIPSOID.OFF"),
        &shrinkwrap::shapes::ellipsoid(DVec3::new(1.0, 0.6, 0.9), 2),
    );
    std::fs::write(
        dir.join("sub/garbage.stl"),
        b"solid nothing\n this is no STL\n",
    )
    .unwrap();
    let mut open = shrinkwrap::shapes::icosphere(2);
    open.faces.truncate(open.faces.len() - 3);
    io(&dir.join("open.obj"), &open).unwrap();
    std::fs::write(dir.join("notes.txt"), "not a mesh").unwrap();
    io(
        &dir.join(".hidden/skip.obj"),
        &shrinkwrap::shapes::icosphere(1),
    )
    .unwrap();
}

fn rows_by_path(csv: &Path) -> BTreeMap<String, Row> {
    batch::read_summary(csv)
        .unwrap()
        .into_iter()
        .map(|r| (r.path.clone(), r))
        .collect()
}

/// `dir/in`, holding `mesh` as `name`: an input folder of one mesh.
fn one_mesh_folder(dir: &Path, name: &str, mesh: &shrinkwrap::TriMesh) -> std::path::PathBuf {
    let input = dir.join("in");
    std::fs::create_dir_all(&input).unwrap();
    shrinkwrap::mesh::io::write_mesh(&input.join(name), mesh).unwrap();
    input
}

/// `batch IN OUT --jobs 2 --quiet` with `--levels 2` unless `extra` names the levels.
fn run_batch(input: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = shrinkwrap();
    cmd.arg("batch").arg(input).arg(out);
    if !extra.contains(&"--levels") {
        cmd.args(["--levels", "2"]);
    }
    cmd.args(["--jobs", "2", "--quiet"])
        .args(extra)
        .output()
        .unwrap()
}

/// Everything under `dir` whose name marks an unfinished conversion.
fn partial_folders(dir: &Path) -> Vec<PathBuf> {
    walk(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(".partial-"))
        .collect()
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            out.push(e.path());
            if e.path().is_dir() {
                out.extend(walk(&e.path()));
            }
        }
    }
    out
}

#[test]
fn batch_gives_each_file_its_status_and_a_rerun_skips_the_finished_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let (input, out) = (tmp.path().join("in"), tmp.path().join("out"));
    dataset(&input);

    let first = run_batch(&input, &out, &[]);
    assert_eq!(
        first.status.code(),
        Some(1),
        "a batch with failures exits 1: {}",
        String::from_utf8_lossy(&first.stderr)
    );
    let rows = rows_by_path(&out.join("summary.csv"));
    let status: BTreeMap<&str, &str> = rows
        .iter()
        .map(|(p, r)| (p.as_str(), r.status.as_str()))
        .collect();
    assert_eq!(
        status,
        BTreeMap::from([
            ("ellipsoid.obj", "ok"),
            ("open.obj", "not_closed"),
            ("sub/ELLIPSOID.OFF", "ok"),
            ("sub/deeper/sphere.ply", "ok"),
            ("sub/garbage.stl", "parse"),
        ])
    );
    for (path, row) in &rows {
        let folder = out.join(path);
        if row.status == "ok" {
            let base = row.base_faces.unwrap();
            assert_eq!(row.faces_out, Some(base * 16), "{path}");
            assert!(row.faces_in.unwrap() >= 320, "{path}");
            assert!(row.hausdorff.unwrap() > 0.0 && row.hausdorff.unwrap() < 0.1);
            assert!(row.rms.unwrap() > 0.0 && row.rms.unwrap() <= row.hausdorff.unwrap());
            assert!(row.min_angle_p1_deg.unwrap() > 0.0);
            assert!(row.seconds > 0.0);
            // The quality columns are the report's own figures.
            let report: serde_json::Value =
                serde_json::from_slice(&std::fs::read(folder.join("report.json")).unwrap())
                    .unwrap();
            let s = &report["summary"];
            assert_eq!(
                (row.below_5deg, row.folded_edges),
                (
                    s["angles"]["below_5deg"].as_u64().map(|v| v as usize),
                    s["folded_edges"].as_u64().map(|v| v as usize)
                ),
                "{path}"
            );
            assert_eq!(row.patch_area_cv, s["patch_area_cv"].as_f64(), "{path}");
            assert!(row.patch_area_cv.unwrap() > 0.0, "{path}");
            for f in [
                "remeshed.obj",
                "report.json",
                "batch.json",
                "hierarchy/level_0.obj",
                "hierarchy/level_2.obj",
                "hierarchy/param.txt",
            ] {
                assert!(folder.join(f).is_file(), "{path}: missing {f}");
            }
            let level2 = shrinkwrap::mesh::io::read_mesh(&folder.join("hierarchy/level_2.obj"))
                .unwrap()
                .mesh;
            assert_eq!(Some(level2.faces.len()), row.faces_out);
        } else {
            assert!(!folder.exists(), "{path} failed but has an output folder");
            assert!(!row.message.is_empty(), "{path}: no message");
        }
    }
    assert!(rows["open.obj"].message.contains("not closed"));
    assert!(
        partial_folders(&out).is_empty(),
        "{:?}",
        partial_folders(&out)
    );

    // A rerun converts nothing that is done and keeps its figures.
    let mtime = |p: &Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let before = mtime(&out.join("ellipsoid.obj/remeshed.obj"));
    let second = run_batch(&input, &out, &[]);
    assert_eq!(second.status.code(), Some(1));
    let again = rows_by_path(&out.join("summary.csv"));
    assert_eq!(again.len(), rows.len());
    for (path, row) in &rows {
        let r = &again[path];
        if row.status == "ok" {
            assert_eq!(r.status, "skipped", "{path}");
            assert_eq!(
                (r.faces_in, r.faces_out, r.base_faces, r.hausdorff),
                (row.faces_in, row.faces_out, row.base_faces, row.hausdorff)
            );
        } else {
            assert_eq!(r.status, row.status, "{path}: a failure is tried again");
        }
    }
    assert_eq!(before, mtime(&out.join("ellipsoid.obj/remeshed.obj")));

    // A rerun with other options converts nothing over an earlier result.
    let other = run_batch(&input, &out, &["--levels", "1"]);
    assert_eq!(other.status.code(), Some(1));
    let rows1 = rows_by_path(&out.join("summary.csv"));
    let r = &rows1["ellipsoid.obj"];
    assert_eq!(r.status, "output_exists");
    assert!(r.message.contains("--levels 2"), "{}", r.message);
    assert_eq!(before, mtime(&out.join("ellipsoid.obj/remeshed.obj")));
    // The base strategy is one of those options.
    let other = run_batch(&input, &out, &["--base", "grow"]);
    assert_eq!(other.status.code(), Some(1));
    let r = &rows_by_path(&out.join("summary.csv"))["ellipsoid.obj"];
    assert_eq!(r.status, "output_exists");
    assert!(r.message.contains("--base auto"), "{}", r.message);
    assert_eq!(before, mtime(&out.join("ellipsoid.obj/remeshed.obj")));
    // So is the snap.
    let other = run_batch(&input, &out, &["--no-snap"]);
    assert_eq!(other.status.code(), Some(1));
    let r = &rows_by_path(&out.join("summary.csv"))["ellipsoid.obj"];
    assert_eq!(r.status, "output_exists");
    assert!(!r.message.contains("--no-snap"), "{}", r.message);
    assert_eq!(before, mtime(&out.join("ellipsoid.obj/remeshed.obj")));

    // Once the failures are gone, every mesh has succeeded and the exit status is 0.
    std::fs::remove_file(input.join("open.obj")).unwrap();
    std::fs::remove_file(input.join("sub/garbage.stl")).unwrap();
    let third = run_batch(&input, &out, &[]);
    assert!(third.status.success());
    assert!(
        rows_by_path(&out.join("summary.csv"))
            .values()
            .all(|r| r.status == "skipped")
    );
}

#[test]
fn a_killed_run_leaves_no_folder_that_looks_done() {
    let tmp = tempfile::tempdir().unwrap();
    let (input, out) = (tmp.path().join("in"), tmp.path().join("out"));
    std::fs::create_dir_all(&input).unwrap();
    shrinkwrap::mesh::io::write_mesh(&input.join("a.obj"), &shrinkwrap::shapes::icosphere(2))
        .unwrap();
    // What a kill in the middle leaves: a partial folder with some outputs but no marker.
    let partial = out.join(".a.obj.partial-12345");
    std::fs::create_dir_all(partial.join("hierarchy")).unwrap();
    std::fs::write(partial.join("remeshed.obj"), "v 0 0 0\n").unwrap();
    let o = run_batch(&input, &out, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(rows_by_path(&out.join("summary.csv"))["a.obj"].status, "ok");
    assert!(partial_folders(&out).is_empty());
    // A folder named like the mesh but not finished by the batch is reported, not deleted.
    let foreign = tmp.path().join("out2/a.obj");
    std::fs::create_dir_all(&foreign).unwrap();
    let o = run_batch(&input, &tmp.path().join("out2"), &[]);
    assert_eq!(o.status.code(), Some(1));
    let row = &rows_by_path(&tmp.path().join("out2/summary.csv"))["a.obj"];
    assert_eq!(row.status, "output_exists");
    assert!(foreign.is_dir());

    // An output folder inside the input folder is not read as input, now or on a rerun.
    let inner = input.join("results");
    for status in ["ok", "skipped"] {
        let o = run_batch(&input, &inner, &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let rows = rows_by_path(&inner.join("summary.csv"));
        assert_eq!(rows.keys().collect::<Vec<_>>(), ["a.obj"]);
        assert_eq!(rows["a.obj"].status, status);
    }
}

#[test]
fn shards_partition_the_files_exactly_and_stably() {
    // The hash alone: every path in exactly one of N shards, for several N.
    let paths: Vec<String> = (0..200)
        .map(|i| format!("set/{}/m{i}.obj", i % 7))
        .collect();
    for n in [1u64, 2, 3, 8] {
        let mut count = vec![0usize; n as usize];
        for p in &paths {
            let owners: Vec<u64> = (0..n).filter(|&k| batch::in_shard(p, (k, n))).collect();
            assert_eq!(owners.len(), 1, "{p} in shards {owners:?} of {n}");
            count[owners[0] as usize] += 1;
        }
        // Roughly even (a fair hash puts 200/n ± a few sqrt in each).
        for c in &count {
            assert!(*c as f64 > 0.5 * 200.0 / n as f64, "{n} shards: {count:?}");
        }
    }
    // Stable: FNV-1a's published test vector, so another tool can reproduce the split.
    assert_eq!(batch::fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
    assert_eq!(batch::parse_shard("2/5").unwrap(), (2, 5));
    for bad in ["5/5", "1", "a/2", "0/0"] {
        assert!(batch::parse_shard(bad).is_err(), "{bad}");
    }

    // Through the command line: shards of one folder cover it exactly once, each with its own
    // summary. Garbage files keep this fast (each fails at once with `parse`).
    let tmp = tempfile::tempdir().unwrap();
    let (input, out) = (tmp.path().join("in"), tmp.path().join("out"));
    std::fs::create_dir_all(input.join("x")).unwrap();
    let mut all = Vec::new();
    for i in 0..12 {
        let rel = format!("{}g{i}.obj", if i % 2 == 0 { "x/" } else { "" });
        std::fs::write(input.join(&rel), "v 1 2\nf 1 2 3 4 5\n").unwrap();
        all.push(rel);
    }
    all.sort();
    let mut seen = Vec::new();
    for k in 0..3 {
        let o = run_batch(&input, &out, &["--shard", &format!("{k}/3")]);
        assert_eq!(o.status.code(), Some(1));
        let rows = rows_by_path(&out.join(format!("summary-{k}-of-3.csv")));
        for (p, r) in rows {
            assert_eq!(r.status, "parse", "{p}: {}", r.message);
            assert!(batch::in_shard(&p, (k, 3)));
            seen.push(p);
        }
    }
    seen.sort();
    assert_eq!(seen, all);
    assert!(!out.join("summary.csv").exists());
    let o = run_batch(&input, &out, &["--shard", "3/3"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("K counts from 0"));
}

#[test]
fn a_slow_mesh_is_killed_at_the_timeout_and_a_crash_is_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let (input, out) = (tmp.path().join("in"), tmp.path().join("out"));
    std::fs::create_dir_all(&input).unwrap();
    shrinkwrap::mesh::io::write_mesh(&input.join("big.obj"), &shrinkwrap::shapes::icosphere(2))
        .unwrap();
    // Level 9 of this sphere has 20 · 4^9 = 5.2M faces: far more than a second's work.
    let start = std::time::Instant::now();
    let o = shrinkwrap()
        .arg("batch")
        .arg(&input)
        .arg(&out)
        .args(["--levels", "9", "--quiet", "--timeout-per-mesh", "1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let row = &rows_by_path(&out.join("summary.csv"))["big.obj"];
    assert_eq!(row.status, "timeout", "{}", row.message);
    assert!(row.seconds >= 1.0 && row.seconds < 10.0, "{}", row.seconds);
    assert!(start.elapsed() < Duration::from_secs(30));
    assert!(!out.join("big.obj").exists());
    assert!(partial_folders(&out).is_empty());

    // A child that dies by a signal (as a segfault or the OOM killer would), run through the
    // library with a stand-in executable: `crashed`, and the batch goes on.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let fake = tmp.path().join("fake-shrinkwrap");
        std::fs::write(&fake, "#!/bin/sh\nkill -SEGV $$\n").unwrap();
        std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
        std::fs::write(input.join("other.off"), "OFF\n").unwrap();
        let summary = batch::run(
            &fake,
            &input,
            &tmp.path().join("out-fake"),
            &BatchOptions {
                levels: 1,
                jobs: 2,
                ..Default::default()
            },
            &|_, _, _| {},
        )
        .unwrap();
        assert_eq!(summary.rows.len(), 2);
        for r in &summary.rows {
            assert_eq!(r.status, "crashed", "{}", r.path);
            assert!(r.message.contains("signal 11"), "{}", r.message);
        }
        assert!(!summary.all_succeeded());
    }
}

#[test]
fn batch_over_the_real_meshes_and_bad() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let o = run_batch(&dir, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "bad/ makes the batch fail");
    let rows = rows_by_path(&out.join("summary.csv"));
    let mut want: BTreeMap<String, &str> = common::REAL_MESHES
        .iter()
        .map(|m| (m.to_string(), "ok"))
        .collect();
    want.insert("bad/cow.obj".into(), "non_manifold_vertex");
    want.insert("bad/fertility.off".into(), "not_genus_zero");
    want.insert("bad/stanford-bunny.obj".into(), "not_closed");
    let got: BTreeMap<String, &str> = rows
        .iter()
        .map(|(p, r)| (p.clone(), r.status.as_str()))
        .collect();
    assert_eq!(got, want, "{rows:#?}");
    for (p, r) in &rows {
        if r.status == "ok" {
            assert_eq!(r.faces_out, Some(r.base_faces.unwrap() * 16), "{p}");
            assert!(r.hausdorff.unwrap() < 0.5, "{p}");
        }
    }
    // The rerun skips everything that succeeded (and tries the bad ones again).
    let o = run_batch(&dir, &out, &[]);
    assert_eq!(o.status.code(), Some(1));
    for (p, r) in rows_by_path(&out.join("summary.csv")) {
        let expect = if want[&p] == "ok" {
            "skipped"
        } else {
            want[&p]
        };
        assert_eq!(r.status, expect, "{p}");
    }
}

/// `--no-snap` reaches every child: its report says the snap was off, where the same cube
/// converted without it had its corners snapped.
#[test]
fn no_snap_is_passed_on_to_each_mesh() {
    let tmp = tempfile::tempdir().unwrap();
    let input = one_mesh_folder(tmp.path(), "cube.obj", &common::cube());
    for (out, extra, snap) in [("on", &[][..], true), ("off", &["--no-snap"][..], false)] {
        let out = tmp.path().join(out);
        let o = run_batch(&input, &out, &[&["--levels", "3"][..], extra].concat());
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("cube.obj/report.json")).unwrap(),
        )
        .unwrap();
        let s = &report["summary"];
        let snapped = common::snapped_in(s);
        assert_eq!(s["snap"], snap, "{extra:?}");
        assert_eq!(snapped > 0, snap, "{extra:?}: {snapped} snapped");
    }
}

/// `--no-second-opinion` reaches every child: a flat ellipsoid that misses a fidelity goal
/// at level 2 gets second opinions by default and none with it; the batch's marker records
/// the setting, so a rerun with the other one does not take the finished mesh as done.
#[test]
fn no_second_opinion_is_passed_on_to_each_mesh() {
    let tmp = tempfile::tempdir().unwrap();
    let flat = shrinkwrap::shapes::ellipsoid(glam::DVec3::new(1.0, 0.5, 0.1), 3);
    let input = one_mesh_folder(tmp.path(), "flat.obj", &flat);
    for (out, extra, finished) in [
        ("on", &[][..], true),
        ("off", &["--no-second-opinion"][..], false),
    ] {
        let out = tmp.path().join(out);
        let o = run_batch(&input, &out, extra);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("flat.obj/report.json")).unwrap(),
        )
        .unwrap();
        let opinions = report["summary"]["second_opinions"].as_array().unwrap();
        assert_eq!(!opinions.is_empty(), finished, "{extra:?}: {opinions:?}");
    }
    let o = run_batch(&input, &tmp.path().join("on"), &["--no-second-opinion"]);
    assert_eq!(o.status.code(), Some(1));
    let row = &rows_by_path(&tmp.path().join("on/summary.csv"))["flat.obj"];
    assert_eq!(row.status, "output_exists", "{row:?}");
}

/// The batch's `--memory-limit` is shared among the meshes converted at once: each child
/// gets its share, and a mesh that does not fit in it fails as `too_large` while the batch
/// goes on.
#[test]
fn memory_limit_is_shared_among_the_children() {
    let tmp = tempfile::tempdir().unwrap();
    let input = one_mesh_folder(tmp.path(), "cube.obj", &common::cube());
    let out = tmp.path().join("out");
    let o = run_batch(&input, &out, &["--levels", "8", "--memory-limit", "0.002"]);
    assert_eq!(o.status.code(), Some(1));
    let rows = rows_by_path(&out.join("summary.csv"));
    let row = &rows["cube.obj"];
    assert_eq!(row.status, "too_large", "{row:?}");
    assert!(row.message.contains("or fewer"), "{row:?}");
    // One mesh has the whole limit to itself: no word of sharing it.
    assert!(!row.message.contains("fewer --jobs"), "{row:?}");
    // Two meshes at once share it, and the message says so.
    std::fs::copy(input.join("cube.obj"), input.join("cube2.obj")).unwrap();
    let out = tmp.path().join("two");
    let o = run_batch(&input, &out, &["--levels", "8", "--memory-limit", "0.002"]);
    assert_eq!(o.status.code(), Some(1));
    let row = &rows_by_path(&out.join("summary.csv"))["cube2.obj"];
    assert_eq!(row.status, "too_large", "{row:?}");
    assert!(
        row.message.contains("1/2") && row.message.contains("fewer --jobs"),
        "{row:?}"
    );
    // Within the limit the meshes convert.
    let out = tmp.path().join("ok");
    let o = run_batch(&input, &out, &["--levels", "2", "--memory-limit", "1"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for row in rows_by_path(&out.join("summary.csv")).values() {
        assert_eq!(row.status, "ok", "{row:?}");
    }
}

/// A summary or a `batch.json` row written before the quality columns (`below_5deg`,
/// `folded_edges`, `patch_area_cv`) still reads, with those columns empty.
#[test]
fn rows_written_before_the_quality_columns_still_read() {
    let tmp = tempfile::tempdir().unwrap();
    let csv = tmp.path().join("summary.csv");
    std::fs::write(
        &csv,
        "path,status,message,faces_in,faces_out,base_faces,hausdorff,rms,min_angle_p1_deg,seconds\n\
         a.obj,ok,,20,320,20,0.01,0.001,30.5,1.5\n",
    )
    .unwrap();
    let rows = batch::read_summary(&csv).unwrap();
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!(
        (r.faces_out, r.min_angle_p1_deg, r.seconds),
        (Some(320), Some(30.5), 1.5)
    );
    assert_eq!(
        (r.below_5deg, r.folded_edges, r.patch_area_cv),
        (None, None, None)
    );
    let json = r#"{"path":"a.obj","status":"ok","message":"","faces_in":20,"faces_out":320,
        "base_faces":20,"hausdorff":0.01,"rms":0.001,"min_angle_p1_deg":30.5,"seconds":1.5}"#;
    let row: Row = serde_json::from_str(json).unwrap();
    assert_eq!(&row, r);
}
