//! The command line as a user meets it: outputs, reports, and errors on bad input.

mod common;

use std::path::Path;
use std::process::Command;

fn shrinkwrap() -> Command {
    Command::new(env!("CARGO_BIN_EXE_shrinkwrap"))
}

/// `shrinkwrap remesh INPUT -o OUT`, for more arguments to be added.
fn remesh(input: &Path, out: &Path) -> Command {
    let mut cmd = shrinkwrap();
    cmd.arg("remesh").arg(input).arg("-o").arg(out);
    cmd
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn demo_writes_input_hierarchy_remesh_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let status = shrinkwrap()
        .args(["demo", "--levels", "3", "--quiet", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    for f in [
        "input.obj",
        "remeshed.obj",
        "report.json",
        "hierarchy/level_0.obj",
        "hierarchy/level_3.obj",
        "hierarchy/param.txt",
    ] {
        assert!(out.join(f).is_file(), "missing {f}");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let s = &report["summary"];
    let base = s["base_faces"].as_u64().unwrap();
    assert_eq!(s["output_faces"].as_u64().unwrap(), base * 64);
    assert_eq!(s["sphere_flips"].as_u64().unwrap(), 0);
    for key in ["hausdorff", "rms"] {
        assert!(s["distances"][key].as_f64().unwrap() > 0.0);
    }
    for key in ["min_deg", "p1_deg", "mean_deg"] {
        assert!(s["angles"][key].as_f64().unwrap() > 0.0);
    }
    for key in ["validate", "parameterize", "base_mesh", "shrink_wrap"] {
        assert!(s["seconds"][key].as_f64().is_some(), "no time for {key}");
    }
    // The parameterization file: one line per vertex of the finest level.
    let param = std::fs::read_to_string(out.join("hierarchy/param.txt")).unwrap();
    let rows: Vec<&str> = param
        .lines()
        .filter(|l| !l.starts_with('#'))
        .skip(1)
        .collect();
    assert_eq!(rows.len() as u64, s["output_vertices"].as_u64().unwrap());
    for r in rows.iter().take(50) {
        let v: Vec<f64> = r.split_whitespace().map(|x| x.parse().unwrap()).collect();
        assert_eq!(v.len(), 4);
        assert!((v[0] as u64) < base);
        assert!((v[1] + v[2] + v[3] - 1.0).abs() < 1e-12);
    }
}

#[test]
fn remesh_writes_obj_and_ply_and_the_hierarchy() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.obj");
    shrinkwrap::mesh::io::write_mesh(
        &input,
        &shrinkwrap::shapes::ellipsoid(glam::DVec3::new(1.5, 1.0, 0.7), 3),
    )
    .unwrap();
    for ext in ["obj", "ply"] {
        let out = dir.path().join(format!("out.{ext}"));
        let h = dir.path().join(format!("h_{ext}"));
        let st = remesh(&input, &out)
            .args(["--levels", "2", "-q", "--hierarchy"])
            .arg(&h)
            .status()
            .unwrap();
        assert!(st.success());
        let back = shrinkwrap::mesh::io::read_mesh(&out).unwrap().mesh;
        let l2 = shrinkwrap::mesh::io::read_mesh(&h.join("level_2.obj"))
            .unwrap()
            .mesh;
        assert_eq!(back.faces, l2.faces);
        assert_eq!(
            files_in(&h),
            ["level_0.obj", "level_1.obj", "level_2.obj", "param.txt"]
        );
    }
}

/// `--canonical-order`: a file and a renumbered copy of it (vertices reversed, faces reversed,
/// corners rotated) give byte-identical outputs, and the report says the option was on.
#[test]
fn canonical_order_flag_gives_the_same_output_for_a_renumbered_file() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = shrinkwrap::shapes::ellipsoid(glam::DVec3::new(1.5, 1.0, 0.7), 3);
    let n = mesh.positions.len() as u32;
    let renumbered = shrinkwrap::TriMesh::new(
        mesh.positions.iter().rev().copied().collect(),
        mesh.faces
            .iter()
            .rev()
            .map(|f| [n - 1 - f[1], n - 1 - f[2], n - 1 - f[0]])
            .collect(),
    );
    let mut outputs = Vec::new();
    for (name, m) in [("a", &mesh), ("b", &renumbered)] {
        let input = dir.path().join(format!("{name}.obj"));
        shrinkwrap::mesh::io::write_mesh(&input, m).unwrap();
        let out = dir.path().join(format!("{name}-out.obj"));
        let report = dir.path().join(format!("{name}.json"));
        let st = remesh(&input, &out)
            .args(["--levels", "2", "-q", "--canonical-order", "--report"])
            .arg(&report)
            .status()
            .unwrap();
        assert!(st.success());
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        assert_eq!(r["summary"]["canonical_order"], true);
        outputs.push(std::fs::read(&out).unwrap());
    }
    assert!(outputs[0] == outputs[1], "the outputs differ");
}

/// `--no-snap`: the report says the snap was off and no vertex was snapped, where the
/// default run of the same cube snaps its corners.
#[test]
fn no_snap_flag_turns_the_snap_off() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("cube.obj");
    shrinkwrap::mesh::io::write_mesh(&input, &common::cube()).unwrap();
    let mut reports = Vec::new();
    for (name, flags) in [("on", &[][..]), ("off", &["--no-snap"][..])] {
        let out = dir.path().join(format!("{name}.obj"));
        let report = dir.path().join(format!("{name}.json"));
        let st = remesh(&input, &out)
            .args(["--levels", "3", "-q"])
            .args(flags)
            .arg("--report")
            .arg(&report)
            .status()
            .unwrap();
        assert!(st.success(), "{name}");
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
        let snapped = common::snapped_in(&r["summary"]);
        reports.push((r["summary"]["snap"].as_bool().unwrap(), snapped));
    }
    assert!(
        reports[0].0 && reports[0].1 >= 8,
        "default: {:?}",
        reports[0]
    );
    assert_eq!(reports[1], (false, 0), "--no-snap");
}

/// `--memory-limit` below the run's estimate: exit 1 with the levels that fit, no output file
/// and no report; a limit that is not a positive number is an invalid option.
#[test]
fn memory_limit_refuses_a_run_that_does_not_fit() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("cube.obj");
    shrinkwrap::mesh::io::write_mesh(&input, &common::cube()).unwrap();
    let out = dir.path().join("out.obj");
    let error = dir.path().join("error.json");
    let o = remesh(&input, &out)
        .args(["--levels", "8", "--memory-limit", "0.001", "-q"])
        .arg("--error-report")
        .arg(&error)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("--levels 8 gives") && stderr.contains("over the --memory-limit"),
        "{stderr}"
    );
    assert!(stderr.contains("or fewer"), "{stderr}");
    assert!(!out.exists(), "an output was written");
    let e: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&error).unwrap()).unwrap();
    assert_eq!(e["kind"], "too_large");
    for bad in ["0", "-1", "nan"] {
        let o = remesh(&input, &out)
            .args(["--levels", "2", "-q"])
            .arg(format!("--memory-limit={bad}"))
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{bad}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains("--memory-limit"), "{bad}: {stderr}");
    }
}

/// Every bad mesh: non-zero exit, a message naming the problem, no output file, input untouched.
#[test]
fn bad_meshes_fail_cleanly() {
    let Some(dir) = common::meshes_dir() else {
        return;
    };
    let cases = [
        ("bad/stanford-bunny.obj", "not closed"),
        ("bad/cow.obj", "pinch"),
        ("bad/fertility.off", "genus 4"),
    ];
    for (name, needle) in cases {
        let input = dir.join(name);
        let before = std::fs::read(&input).unwrap();
        let out = tempfile::tempdir().unwrap();
        let o = remesh(&input, &out.path().join("x.obj"))
            .arg("--report")
            .arg(out.path().join("r.json"))
            .output()
            .unwrap();
        assert!(!o.status.success(), "{name} was accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(needle),
            "{name}: message {err:?} does not mention {needle:?}"
        );
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(
            files_in(out.path()).is_empty(),
            "{name} left {:?}",
            files_in(out.path())
        );
        assert_eq!(std::fs::read(&input).unwrap(), before);
    }
}

#[test]
fn garbage_and_bad_arguments_fail_with_a_message() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.ply");
    std::fs::write(&junk, b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nend_header\n").unwrap();
    let out = dir.path().join("o.obj");
    let o = remesh(&junk, &out).output().unwrap();
    assert!(!o.status.success());
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    assert!(!out.exists());
    // Output over the input is refused.
    let input = dir.path().join("in.obj");
    shrinkwrap::mesh::io::write_mesh(&input, &shrinkwrap::shapes::icosphere(2)).unwrap();
    let before = std::fs::read(&input).unwrap();
    let o = remesh(&input, &input).output().unwrap();
    assert!(!o.status.success());
    assert_eq!(std::fs::read(&input).unwrap(), before);
    // Unsupported output extension, odd base face count, too many levels.
    for args in [
        vec!["-o", "x.stl"],
        vec!["-o", "x.obj", "--base-faces", "21"],
        vec!["-o", "x.obj", "--levels", "11"],
    ] {
        let o = shrinkwrap()
            .arg("remesh")
            .arg(&input)
            .args(&args)
            .current_dir(dir.path())
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?} accepted");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("error"),
            "{args:?}"
        );
    }
}

/// An output that cannot be written is refused before any work: the input here is garbage,
/// and the error is still the output's (the input is not even read), and nothing is written.
#[test]
fn unwritable_outputs_are_refused_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.obj");
    std::fs::write(&junk, b"this is not a mesh\n").unwrap();
    let missing = dir.path().join("missing");
    let a_file = dir.path().join("a_file");
    std::fs::write(&a_file, b"x").unwrap();
    let a_folder = dir.path().join("a_folder.obj");
    std::fs::create_dir(&a_folder).unwrap();
    let out = dir.path().join("out.obj");
    let cases: [(Vec<std::ffi::OsString>, &Path, &str); 4] = [
        (
            vec!["-o".into(), missing.join("x.obj").into()],
            &missing,
            "No such file",
        ),
        (
            vec![
                "-o".into(),
                out.clone().into(),
                "--report".into(),
                missing.join("r.json").into(),
            ],
            &missing,
            "No such file",
        ),
        (
            vec![
                "-o".into(),
                out.clone().into(),
                "--hierarchy".into(),
                a_file.clone().into(),
            ],
            &a_file,
            "not a folder",
        ),
        (
            vec!["-o".into(), a_folder.clone().into()],
            &a_folder,
            "it is a folder",
        ),
    ];
    for (args, named, why) in cases {
        let before = files_in(dir.path());
        let o = shrinkwrap()
            .arg("remesh")
            .arg(&junk)
            .args(&args)
            .output()
            .unwrap();
        assert!(!o.status.success(), "{args:?} accepted");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("cannot write") && err.contains(&*named.to_string_lossy()),
            "{args:?}: {err}"
        );
        assert!(err.contains(why), "{args:?}: {err}");
        assert!(!err.contains("junk.obj"), "the input was read first: {err}");
        assert_eq!(files_in(dir.path()), before, "{args:?} wrote something");
        assert!(!missing.exists());
    }
    // The same outputs, writable, are taken: the check leaves nothing behind.
    let input = dir.path().join("in.obj");
    shrinkwrap::mesh::io::write_mesh(&input, &shrinkwrap::shapes::icosphere(2)).unwrap();
    let o = remesh(&input, &out)
        .args(["--levels", "1", "--quiet", "--report"])
        .arg(dir.path().join("r.json"))
        .arg("--hierarchy")
        .arg(dir.path().join("h"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        files_in(dir.path()),
        [
            "a_file",
            "a_folder.obj",
            "h",
            "in.obj",
            "junk.obj",
            "out.obj",
            "out.param.txt",
            "r.json"
        ]
    );
    assert_eq!(files_in(&dir.path().join("h")).len(), 3);
}

/// `--base` picks how S0 is built; the report says which, and what `auto` measured.
#[test]
fn base_flag_chooses_the_base_and_the_report_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.obj");
    shrinkwrap::mesh::io::write_mesh(
        &input,
        &shrinkwrap::shapes::ellipsoid(glam::DVec3::new(2.0, 1.0, 0.6), 3),
    )
    .unwrap();
    // A level-2 run of the ellipsoid into NAME.obj and NAME.json, with `extra` arguments.
    let run = |name: &str, extra: &[&str]| -> serde_json::Value {
        let r = dir.path().join(format!("{name}.json"));
        let status = remesh(&input, &dir.path().join(format!("{name}.obj")))
            .args(["--levels", "2", "--quiet", "--backend", "cpu", "--report"])
            .arg(&r)
            .args(extra)
            .status()
            .unwrap();
        assert!(status.success(), "{extra:?}");
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&r).unwrap()).unwrap();
        v["summary"].clone()
    };
    let grow = run("grow", &["--base", "grow"]);
    assert_eq!(grow["base_strategy"], "grow");
    assert_eq!(grow["base_candidates"].as_array().unwrap().len(), 0);
    let sample = run("sample", &["--base", "sample"]);
    assert_eq!(sample["base_strategy"], "sample");
    assert_eq!(sample["base_faces"], 72);
    let auto = run("auto", &[]);
    let c = auto["base_candidates"].as_array().unwrap();
    // Grown and sampled, and a pinned probe of the winner when it missed the patch-area goal.
    assert!(c.len() == 2 || c.len() == 3, "{c:?}");
    let chosen: Vec<_> = c.iter().filter(|x| x["chosen"] == true).collect();
    assert_eq!(chosen.len(), 1);
    // The written base is the chosen one's, or another's when the chosen one missed a
    // fidelity goal and the other did better (`second_opinions`).
    let finished = auto["second_opinions"].as_array().unwrap();
    let written = finished
        .iter()
        .find(|f| f["kept"] == true)
        .unwrap_or(chosen[0]);
    assert_eq!(auto["base_strategy"], written["strategy"]);
    assert_eq!(auto["base_faces"], written["base_faces"]);
    assert_eq!(auto["base_pinned"], written["pinned"]);
    // --no-second-opinion writes the chosen base's result, whatever it missed.
    let alone = run("alone", &["--no-second-opinion"]);
    assert!(
        alone["second_opinions"].as_array().unwrap().is_empty(),
        "{alone}"
    );
    assert_eq!(alone["base_strategy"], chosen[0]["strategy"]);
    assert_eq!(alone["base_faces"], chosen[0]["base_faces"]);
    if let Some(first) = finished.first() {
        assert_eq!(first["role"], "chosen");
        assert_eq!(alone["distances"], first["goals"]["distances"]);
    }

    // --shape-sweeps reaches the run: the same base, other positions.
    run("swept", &["--base", "grow", "--shape-sweeps", "3"]);
    let read = |name: &str| {
        shrinkwrap::mesh::io::read_mesh(&dir.path().join(format!("{name}.obj")))
            .unwrap()
            .mesh
    };
    let (plain, swept) = (read("grow"), read("swept"));
    assert_eq!(plain.faces, swept.faces);
    assert_ne!(plain.positions, swept.positions);

    let out = remesh(&input, &dir.path().join("bad.obj"))
        .args(["--base", "pyramid"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("grow"));
    assert!(!dir.path().join("bad.obj").exists());
}
