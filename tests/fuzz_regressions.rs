//! Replays every saved fuzz input on stable: each file under `tests/fixtures/fuzz/<target>/`
//! goes through the same body the cargo-fuzz target runs (`imcd::fuzzing`), so a crash once
//! found and fixed stays fixed. A target without its folder, or with an empty one, fails:
//! nothing is skipped silently. `scripts/fuzz` runs the targets themselves (nightly).

use std::path::Path;

#[test]
fn every_saved_fuzz_input_passes_its_target() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/fuzz");
    let mut total = 0;
    for (name, body) in imcd::fuzzing::TARGETS {
        let dir = root.join(name);
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e} (keep one input per target)", dir.display()))
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{}: no saved inputs", dir.display());
        for f in &files {
            let data = std::fs::read(f).unwrap();
            let outcome = std::panic::catch_unwind(|| body(&data));
            assert!(outcome.is_ok(), "{name}: {} fails its target", f.display());
            total += 1;
        }
    }
    // Every folder the fuzz crate has a target for is replayed (and no stray folder waits).
    let targets: Vec<&str> = imcd::fuzzing::TARGETS.iter().map(|(n, _)| *n).collect();
    for e in std::fs::read_dir(&root).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(
            targets.contains(&name.as_str()),
            "{name}: no such fuzz target"
        );
    }
    let fuzz_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/fuzz_targets");
    for t in &targets {
        assert!(
            fuzz_dir.join(format!("{t}.rs")).is_file(),
            "fuzz/fuzz_targets/{t}.rs"
        );
    }
    println!("{total} saved fuzz inputs replayed");
}
