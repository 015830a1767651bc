//! Paths the command line prints carry no `.` or `..` components: the
//! bundled assets' folder was printed as `<repo>/env/../assets` (built from
//! the env crate's folder), which reads as if the robots lived in `env/`.

use std::path::{Component, Path};
use std::process::Command;

#[test]
fn robots_prints_the_assets_folder_without_dot_dot() {
    // The default assets folder is the one under test.
    let out = Command::new(env!("CARGO_BIN_EXE_robocraft"))
        .arg("robots")
        .env_remove("ROBOCRAFT_ASSETS")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout
        .lines()
        .find(|l| l.contains("Bundled robots live in "))
        .unwrap_or_else(|| panic!("no 'Bundled robots live in' in:\n{stdout}"));
    let folder = line
        .split("Bundled robots live in ")
        .nth(1)
        .and_then(|rest| rest.split(';').next())
        .unwrap();
    let folder = Path::new(folder);
    assert!(
        !folder
            .components()
            .any(|c| matches!(c, Component::ParentDir | Component::CurDir)),
        "{line}"
    );
    assert_eq!(
        folder,
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/robots"),
        "{line}"
    );
}
