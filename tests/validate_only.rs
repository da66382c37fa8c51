//! `pbfsim validate --only`: a partial run writes the named sections' files
//! alone, says so in its VALIDATION.md, is byte-identical in a 1-thread and a
//! 2-thread rayon pool, and refuses an unknown section name (listing the
//! known ones).

use pbfsim::analysis::validate::{Scale, ValidationSummary, run_only};
use pbfsim::pipeline::Store;
use std::path::Path;

fn run(threads: usize, out: &Path, store: &Path, only: &[String]) -> Result<ValidationSummary, pbfsim::analysis::validate::Error> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("rayon pool");
    pool.install(|| run_only(out, &Store::open(store), Path::new("stages/validate"), Scale::Tiny, Some(only)))
}

#[test]
fn only_the_track_section_and_reproducible_across_thread_counts() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let only = vec!["track".to_string()];
    let a = run(2, &tmp.path().join("a"), &tmp.path().join("cache_a"), &only).expect("partial study");
    let b = run(1, &tmp.path().join("b"), &tmp.path().join("cache_b"), &only).expect("partial study");
    assert_eq!(a.files, b.files);
    for f in &a.files {
        assert!(f == "VALIDATION.md" || f == "tables/provenance.csv" || f.contains("track_"), "a file of another section: {f}");
        let (x, y) = (std::fs::read(tmp.path().join("a").join(f)).unwrap(), std::fs::read(tmp.path().join("b").join(f)).unwrap());
        assert!(x == y, "{f} differs between 2 threads and 1 thread");
    }
    assert!(a.files.iter().any(|f| f.ends_with(".png")), "the snapshots: {:?}", a.files);
    assert!(a.checks.iter().all(|c| c.id.starts_with('T')), "{:?}", a.checks);
    let md = std::fs::read_to_string(tmp.path().join("a/VALIDATION.md")).unwrap();
    assert!(md.contains("**Partial run** (`--only track`)"));
    assert!(md.contains("## 6. Laser track"));
    assert!(!md.contains("## 1. Packing"));

    let e = run(2, &tmp.path().join("c"), &tmp.path().join("cache_a"), &["no_such_section".to_string()]).err().expect("an unknown section is refused");
    let msg = e.to_string();
    assert!(msg.contains("no_such_section") && msg.contains("track") && msg.contains("cost_heat") && msg.contains("pack"), "{msg}");
}
