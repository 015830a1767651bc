//! `fsutil::RunLock`: one holder per run folder, the holder's pid in the
//! error, release on drop, a stale lock file (a dead holder) taken over.

use robocraft_fsutil::RunLock;

#[test]
fn a_second_lock_on_a_folder_is_refused_naming_the_holder() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let first = RunLock::acquire(&run).unwrap();
    assert!(first.path().ends_with(RunLock::FILE_NAME));
    assert_eq!(first.stale_holder(), None);
    let text = std::fs::read_to_string(first.path()).unwrap();
    assert_eq!(text.trim(), std::process::id().to_string());

    // flock locks are per open file: a second acquire in this process
    // conflicts as another process's would.
    let e = RunLock::acquire(&run).unwrap_err().to_string();
    assert!(
        e.contains(&format!("in use by process {}", std::process::id())) && e.contains("run.lock"),
        "{e}"
    );

    // Released on drop: the file is emptied and the folder can be locked again.
    drop(first);
    assert_eq!(
        std::fs::read_to_string(run.join(RunLock::FILE_NAME)).unwrap(),
        ""
    );
    let again = RunLock::acquire(&run).unwrap();
    assert_eq!(again.stale_holder(), None, "a clean release is not stale");
}

#[test]
fn a_lock_file_left_by_a_dead_process_is_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    // A process that has ended: its pid is in the file, but no lock is held.
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    std::fs::write(dir.path().join(RunLock::FILE_NAME), format!("{dead}\n")).unwrap();
    let lock = RunLock::acquire(dir.path()).unwrap();
    assert_eq!(lock.stale_holder(), Some(dead));
    assert_eq!(
        std::fs::read_to_string(lock.path()).unwrap().trim(),
        std::process::id().to_string()
    );
}

#[test]
fn a_lock_is_refused_across_threads_until_released() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().to_path_buf();
    let lock = RunLock::acquire(&path).unwrap();
    let p = path.clone();
    let refused = std::thread::spawn(move || RunLock::acquire(&p).is_err())
        .join()
        .unwrap();
    assert!(refused);
    drop(lock);
    let taken = std::thread::spawn(move || RunLock::acquire(&path).is_ok())
        .join()
        .unwrap();
    assert!(taken);
}
