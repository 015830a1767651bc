//! Sealed JSON (issue 45): a seal that is deleted, edited round or borrowed
//! from another run does not make a file acceptable; only a format version
//! from before the seal is read without one. And `writes_over`, the test of
//! an output against a command's inputs.

use robocraft_fsutil::{
    SEAL_KEY, read_json_sealed, read_json_sealed_for, read_json_sealed_since, write_json_sealed,
    write_json_sealed_for, writes_over,
};
use serde_json::{Value, json};

fn rewrite(path: &std::path::Path, edit: impl Fn(&mut serde_json::Map<String, Value>)) {
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    edit(v.as_object_mut().unwrap());
    std::fs::write(path, v.to_string()).unwrap();
}

fn err<T: std::fmt::Debug>(r: robocraft_fsutil::Result<T>) -> String {
    r.unwrap_err().to_string()
}

#[test]
fn a_peeled_seal_is_refused_and_an_old_version_is_not() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("state.json");
    write_json_sealed(&p, &json!({"version": 2, "seed": 0})).unwrap();
    let back: Value = read_json_sealed(&p).unwrap();
    assert_eq!(back, json!({"version": 2, "seed": 0}));

    rewrite(&p, |o| {
        o.insert("seed".into(), 5.into());
    });
    assert!(err(read_json_sealed::<Value>(&p)).contains("was changed after"));
    rewrite(&p, |o| {
        o.remove(SEAL_KEY);
    });
    let e = err(read_json_sealed::<Value>(&p));
    assert!(
        e.contains("state.json") && e.contains("has no sha256_of_the_rest"),
        "{e}"
    );
    // A version that has seals, without one: refused too.
    let e = err(read_json_sealed_since::<Value>(&p, "version", 2));
    assert!(e.contains("below 2"), "{e}");
    // Version 1, from before the seal: read as it is.
    rewrite(&p, |o| {
        o.insert("version".into(), 1.into());
    });
    let old: Value = read_json_sealed_since(&p, "version", 2).unwrap();
    assert_eq!(old["seed"], 5);
    // A version that is not a number is no excuse.
    rewrite(&p, |o| {
        o.insert("version".into(), "1".into());
    });
    assert!(err(read_json_sealed_since::<Value>(&p, "version", 2)).contains("has no"));
}

#[test]
fn a_file_of_another_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("snapshot.json");
    write_json_sealed_for(&p, &json!({"mean": [0.5]}), "run-a").unwrap();
    let ours: Value = read_json_sealed_for(&p, "run-a").unwrap();
    assert_eq!(
        ours,
        json!({"mean": [0.5]}),
        "the owner is not part of the value"
    );
    let e = err(read_json_sealed_for::<Value>(&p, "run-b"));
    assert!(
        e.contains("belongs to run run-a") && e.contains("(run-b)"),
        "{e}"
    );
    // An unbound (but sealed) file is no run's.
    write_json_sealed(&p, &json!({"mean": [0.5]})).unwrap();
    assert!(err(read_json_sealed_for::<Value>(&p, "run-a")).contains("belongs to no run"));
}

#[test]
fn an_output_over_or_inside_an_input_is_seen_through_links_and_dots() {
    let tmp = tempfile::tempdir().unwrap();
    let ckpt = tmp.path().join("ckpt");
    std::fs::create_dir_all(&ckpt).unwrap();
    std::fs::write(ckpt.join("weights.safetensors"), "w").unwrap();
    assert!(writes_over(&ckpt.join("weights.safetensors"), &ckpt));
    assert!(writes_over(&ckpt.join("new/deeper.onnx"), &ckpt));
    assert!(writes_over(&tmp.path().join("ckpt/../ckpt"), &ckpt));
    std::os::unix::fs::symlink(&ckpt, tmp.path().join("alias")).unwrap();
    assert!(writes_over(
        &tmp.path().join("alias/weights.safetensors"),
        &ckpt
    ));
    std::fs::hard_link(ckpt.join("weights.safetensors"), tmp.path().join("hard")).unwrap();
    assert!(writes_over(
        &tmp.path().join("hard"),
        &ckpt.join("weights.safetensors")
    ));
    assert!(!writes_over(&tmp.path().join("ckpt2"), &ckpt));
    assert!(!writes_over(&tmp.path().join("model.onnx"), &ckpt));
}
