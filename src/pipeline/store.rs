//! The content-addressed artifact store.
//!
//! Layout under the store root (default `results/cache/`):
//! - `objects/<blake3>.parquet`: artifacts, each named by the hash of its bytes;
//! - `records/<key>.json`: one run record per cache key, written last;
//! - `heads/<scene>/<stage>.json`: the record a scene last used for a stage, only
//!   to explain *why* a stage reruns (never part of any key);
//! - `checkpoints/<checkpoint key>.json`: the saved state of a long stage's
//!   trajectory ([`super::checkpoint`]), its tables ordinary objects.
//!
//! Every file is written to a temporary name and renamed into place, so a crash
//! leaves either the old file or the new one (and, after a kill, at most a
//! temporary `.<name>.<seq>.<pid>.tmp`, which `pbfsim verify` reports and
//! `--repair` removes; a failed write removes its own temporary). Every artifact is re-hashed when
//! read; a mismatch is reported as corrupt and never served.

use super::error::StoreError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

/// Hex blake3 of `bytes`.
pub fn hash_bytes(bytes: &[u8]) -> String {
    blake3::hash(bytes).to_hex().to_string()
}

/// What a run produced, keyed by its cache key.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RunRecord {
    pub stage: String,
    pub stage_version: u32,
    pub pbfsim_version: String,
    /// Hex cache key.
    pub key: String,
    /// The canonical parameters that entered the key (SI, effects that are off
    /// removed).
    pub params: serde_json::Value,
    /// Input slot → artifact hash.
    pub inputs: BTreeMap<String, String>,
    /// Output slot → artifact hash.
    pub outputs: BTreeMap<String, String>,
    /// Wall time of the run in seconds. Informational: it is in the record,
    /// never in an artifact or a key.
    pub wall_time_s: f64,
    /// Facts the stage reported (time step, step count, ...), for humans.
    #[serde(default)]
    pub report: BTreeMap<String, serde_json::Value>,
}

/// A store rooted at a directory.
#[derive(Clone, Debug)]
pub struct Store {
    root: PathBuf,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io { path: path.to_path_buf(), source }
}

/// The temporary sibling of `path` a writer of this process writes before
/// its rename: `.<name>.<seq>.<pid>.tmp`.
fn temporary_for(path: &Path) -> PathBuf {
    let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    // Unique per writer: threads of one process (a local sweep runs points in
    // parallel) must not share a temporary. The sequence number only names
    // the file; the pid stays last, where `pbfsim verify` reads it.
    static WRITES: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let seq = WRITES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    path.with_file_name(format!(".{file_name}.{seq}.{}.tmp", std::process::id()))
}

/// Makes a rename into `dir` durable.
fn sync_dir(dir: Option<&Path>) {
    if let Some(dir) = dir {
        if let Ok(d) = fs::File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// Writes `bytes` to `path` atomically: a sibling temporary file, then rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let tmp = temporary_for(path);
    let written = (|| {
        use std::io::Write;
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        // A full disk or a size limit: leave no partial temporary behind.
        let _ = fs::remove_file(&tmp);
        return Err(io(&tmp)(e));
    }
    // Make the rename itself durable.
    sync_dir(path.parent());
    Ok(())
}

/// An artifact written to the store piece by piece ([`Store::object_writer`]):
/// the bytes go to a temporary file of the objects directory and into a
/// hasher as they come, and [`ObjectWriter::commit`] renames the file to
/// the object named by its hash, as [`Store::put_object`] would have stored
/// the same bytes (atomic: a kill leaves a temporary for `pbfsim verify`,
/// never a partial object). Dropped uncommitted (a failed stage), it removes
/// its temporary.
pub struct ObjectWriter {
    store: Store,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<fs::File>>,
    hasher: blake3::Hasher,
    bytes: u64,
}

impl std::io::Write for ObjectWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let f = self.file.as_mut().ok_or_else(|| std::io::Error::other("object writer already committed"))?;
        let n = f.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.as_mut().map_or(Ok(()), |f| f.flush())
    }
}

impl ObjectWriter {
    /// Bytes written so far.
    pub fn len(&self) -> u64 {
        self.bytes
    }

    pub fn is_empty(&self) -> bool {
        self.bytes == 0
    }

    /// Syncs the file and renames it to `objects/<hash>.parquet`; returns the
    /// hash. An existing object with the right bytes is kept (the temporary
    /// is removed); a corrupt one is replaced.
    pub fn commit(mut self) -> Result<String, StoreError> {
        let file = self.file.take().ok_or_else(|| StoreError::Malformed("object writer already committed".into()))?;
        let hash = self.hasher.finalize().to_hex().to_string();
        let path = self.store.object_path(&hash);
        let synced = file.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all());
        if let Err(e) = synced {
            return Err(io(&self.tmp)(e));
        }
        if self.store.verify_object(&hash).is_ok() {
            let _ = fs::remove_file(&self.tmp);
        } else {
            fs::rename(&self.tmp, &path).map_err(io(&path))?;
            sync_dir(path.parent());
        }
        Ok(hash)
    }
}

impl Drop for ObjectWriter {
    fn drop(&mut self) {
        // Uncommitted, or the rename failed: leave no temporary behind.
        let _ = fs::remove_file(&self.tmp);
    }
}

impl Store {
    pub fn open(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn object_path(&self, hash: &str) -> PathBuf {
        self.root.join("objects").join(format!("{hash}.parquet"))
    }

    fn record_path(&self, key: &str) -> PathBuf {
        self.root.join("records").join(format!("{key}.json"))
    }

    fn head_path(&self, scene: &str, stage: &str) -> PathBuf {
        self.root.join("heads").join(scene).join(format!("{stage}.json"))
    }

    /// Stores artifact bytes under their hash and returns the hash. An existing
    /// object with the right bytes is kept; a corrupt one is replaced.
    pub fn put_object(&self, bytes: &[u8]) -> Result<String, StoreError> {
        let hash = hash_bytes(bytes);
        let path = self.object_path(&hash);
        if self.verify_object(&hash).is_ok() {
            return Ok(hash);
        }
        write_atomic(&path, bytes)?;
        Ok(hash)
    }

    /// A writer of an artifact too large to hold in memory ([`ObjectWriter`]).
    pub fn object_writer(&self) -> Result<ObjectWriter, StoreError> {
        let dir = self.root.join("objects");
        fs::create_dir_all(&dir).map_err(io(&dir))?;
        remove_dead_streams(&dir);
        let tmp = temporary_for(&dir.join("stream.parquet"));
        let file = fs::File::create(&tmp).map_err(io(&tmp))?;
        Ok(ObjectWriter { store: self.clone(), tmp, file: Some(std::io::BufWriter::with_capacity(1 << 16, file)), hasher: blake3::Hasher::new(), bytes: 0 })
    }

    /// Reads an artifact's bytes and checks them against its hash.
    pub fn get_object(&self, hash: &str) -> Result<Vec<u8>, StoreError> {
        let path = self.object_path(hash);
        let bytes = match fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(StoreError::Missing(hash.to_string())),
            Err(e) => return Err(io(&path)(e)),
        };
        let actual = hash_bytes(&bytes);
        if actual != hash {
            return Err(StoreError::Corrupt { hash: hash.to_string(), actual });
        }
        Ok(bytes)
    }

    /// Checks that an artifact exists and hashes correctly, reading it in
    /// blocks (an artifact is not held whole to be checked).
    pub fn verify_object(&self, hash: &str) -> Result<(), StoreError> {
        use std::io::Read;
        let path = self.object_path(hash);
        let mut file = match fs::File::open(&path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(StoreError::Missing(hash.to_string())),
            Err(e) => return Err(io(&path)(e)),
        };
        let mut hasher = blake3::Hasher::new();
        let mut buf = vec![0u8; 1 << 16];
        loop {
            match file.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    hasher.update(&buf[..n]);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(io(&path)(e)),
            }
        }
        let actual = hasher.finalize().to_hex().to_string();
        if actual != hash {
            return Err(StoreError::Corrupt { hash: hash.to_string(), actual });
        }
        Ok(())
    }

    /// Resolves a unique hash prefix (at least 6 hex digits) to a full hash.
    pub fn resolve_prefix(&self, prefix: &str) -> Result<Option<String>, StoreError> {
        if prefix.len() < 6 || !prefix.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Ok(None);
        }
        let hits: Vec<String> = self.object_hashes()?.into_iter().filter(|h| h.starts_with(prefix)).collect();
        Ok(if hits.len() == 1 { hits.into_iter().next() } else { None })
    }

    /// Every object hash in the store, sorted.
    pub fn object_hashes(&self) -> Result<Vec<String>, StoreError> {
        list_stems(&self.root.join("objects"), ".parquet")
    }

    /// The record of a key, if any.
    pub fn record(&self, key: &str) -> Result<Option<RunRecord>, StoreError> {
        read_json(&self.record_path(key))
    }

    /// Writes a run record (after all of its artifacts).
    pub fn put_record(&self, rec: &RunRecord) -> Result<(), StoreError> {
        write_json(&self.record_path(&rec.key), rec)
    }

    /// Every run record, sorted by key.
    pub fn records(&self) -> Result<Vec<RunRecord>, StoreError> {
        let dir = self.root.join("records");
        let names: Vec<String> = list_stems(&dir, ".json")?.into_iter().map(|k| format!("{k}.json")).collect();
        let mut out = Vec::new();
        for n in names {
            if let Some(r) = read_json(&dir.join(n))? {
                out.push(r);
            }
        }
        Ok(out)
    }

    /// The record a scene last used for a stage.
    pub fn head(&self, scene: &str, stage: &str) -> Result<Option<RunRecord>, StoreError> {
        read_json(&self.head_path(scene, stage))
    }

    /// Records what `scene` used for a stage, and that this was the stage's
    /// latest run in the store (for `pbfsim show STAGE`).
    pub fn set_head(&self, scene: &str, rec: &RunRecord) -> Result<(), StoreError> {
        write_json(&self.head_path(scene, &rec.stage), rec)?;
        write_json(&self.root.join("last").join(format!("{}.json", rec.stage)), rec)
    }

    /// The latest run of a stage in this store, whatever the scene.
    pub fn last(&self, stage: &str) -> Result<Option<RunRecord>, StoreError> {
        read_json(&self.root.join("last").join(format!("{stage}.json")))
    }

    /// Deletes every object no record (run or checkpoint) references;
    /// returns the deleted hashes.
    pub fn gc(&self) -> Result<Vec<String>, StoreError> {
        let mut live = std::collections::BTreeSet::new();
        for r in self.records()? {
            live.extend(r.outputs.values().cloned());
            live.extend(r.inputs.values().cloned());
        }
        live.extend(super::checkpoint::referenced_objects(self)?);
        let mut removed = Vec::new();
        for h in self.object_hashes()? {
            if !live.contains(&h) {
                let p = self.object_path(&h);
                fs::remove_file(&p).map_err(io(&p))?;
                removed.push(h);
            }
        }
        Ok(removed)
    }
}

/// Removes the partial streams (`.stream.parquet.<seq>.<pid>.tmp` in
/// `objects/`) of writers that died, i.e. of a stage killed while streaming
/// an output, so they do not outlive the next run that streams (`pbfsim
/// verify` reports any temporary, `--repair` removes it). A writer that is
/// alive, this process included, keeps its stream; without `/proc` nothing
/// is removed.
fn remove_dead_streams(dir: &Path) {
    if !Path::new("/proc/self").exists() {
        return;
    }
    let Ok(entries) = fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(stem) = name.strip_prefix(".stream.parquet.").and_then(|n| n.strip_suffix(".tmp")) else { continue };
        let Some(pid) = stem.rsplit('.').next().and_then(|p| p.parse::<u32>().ok()) else { continue };
        if pid != std::process::id() && !Path::new("/proc").join(pid.to_string()).exists() {
            tracing::info!("removing the partial stream {} of a killed run", e.path().display());
            let _ = fs::remove_file(e.path());
        }
    }
}

/// Stems of the files in `dir` ending in `suffix`, sorted; temporary files
/// (leading dot) are skipped and a missing directory is empty.
fn list_stems(dir: &Path, suffix: &str) -> Result<Vec<String>, StoreError> {
    let entries = match fs::read_dir(dir) {
        Ok(entries) => entries,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(dir)(e)),
    };
    let mut out = Vec::new();
    for e in entries {
        let name = e.map_err(io(dir))?.file_name().to_string_lossy().into_owned();
        if let Some(stem) = name.strip_suffix(suffix) {
            if !stem.starts_with('.') {
                out.push(stem.to_string());
            }
        }
    }
    out.sort();
    Ok(out)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<Option<T>, StoreError> {
    match fs::read(path) {
        Ok(b) => serde_json::from_slice(&b)
            .map(Some)
            .map_err(|e| StoreError::Record { path: path.to_path_buf(), message: e.to_string() }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(io(path)(e)),
    }
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<(), StoreError> {
    let mut bytes = serde_json::to_vec_pretty(v)
        .map_err(|e| StoreError::Record { path: path.to_path_buf(), message: e.to_string() })?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_are_verified_on_read() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path());
        let h = s.put_object(b"hello").unwrap();
        assert_eq!(s.get_object(&h).unwrap(), b"hello");
        fs::write(s.object_path(&h), b"hellO").unwrap();
        assert!(matches!(s.get_object(&h), Err(StoreError::Corrupt { .. })));
        // Putting the same bytes again repairs the object.
        assert_eq!(s.put_object(b"hello").unwrap(), h);
        assert_eq!(s.get_object(&h).unwrap(), b"hello");
        assert!(matches!(s.get_object(&"0".repeat(64)), Err(StoreError::Missing(_))));
    }

    #[test]
    fn a_streamed_object_is_the_object_of_its_bytes() {
        use std::io::Write;
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path());
        let mut w = s.object_writer().unwrap();
        w.write_all(b"hel").unwrap();
        w.write_all(b"lo").unwrap();
        assert_eq!(w.len(), 5);
        let h = w.commit().unwrap();
        assert_eq!(h, hash_bytes(b"hello"));
        assert_eq!(s.get_object(&h).unwrap(), b"hello");
        // The same bytes again: one object, no temporary left.
        let mut w = s.object_writer().unwrap();
        w.write_all(b"hello").unwrap();
        assert_eq!(w.commit().unwrap(), h);
        // Dropped uncommitted: nothing left.
        let mut w = s.object_writer().unwrap();
        w.write_all(b"partial").unwrap();
        drop(w);
        let names = || fs::read_dir(dir.path().join("objects")).unwrap().map(|e| e.unwrap().file_name()).collect::<Vec<_>>();
        assert_eq!(names().len(), 1, "{:?}", names());
        // A killed writer's partial stream (pid 0 is never a user process)
        // goes with the next stream; a live writer's (ours) stays.
        fs::write(dir.path().join("objects").join(".stream.parquet.7.0.tmp"), b"part").unwrap();
        let live = s.object_writer().unwrap();
        assert_eq!(names().len(), 2, "{:?}", names());
        let again = s.object_writer().unwrap();
        assert_eq!(names().len(), 3, "our own stream is kept: {:?}", names());
        drop((live, again));
        assert_eq!(names().len(), 1, "{:?}", names());
    }

    #[test]
    fn atomic_write_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a/b/c.json");
        write_atomic(&p, b"x").unwrap();
        write_atomic(&p, b"y").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"y");
        let names: Vec<_> = fs::read_dir(p.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn gc_keeps_referenced_objects() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path());
        let keep = s.put_object(b"keep").unwrap();
        let drop = s.put_object(b"drop").unwrap();
        let rec = RunRecord {
            stage: "pack".into(),
            stage_version: 1,
            pbfsim_version: "0".into(),
            key: "k".into(),
            params: serde_json::Value::Null,
            inputs: BTreeMap::new(),
            outputs: [("particles".to_string(), keep.clone())].into_iter().collect(),
            wall_time_s: 0.0,
            report: BTreeMap::new(),
        };
        s.put_record(&rec).unwrap();
        assert_eq!(s.gc().unwrap(), vec![drop]);
        assert!(s.verify_object(&keep).is_ok());
    }
}
