//! Content-addressed blob files: `<root>/<sha[0..2]>/<sha>`. A blob is written to a
//! temporary file in its process's own folder under `<root>/tmp/`, fsynced and renamed
//! into place before any row points at it, so a crash leaves either the whole file or
//! nothing (and the leftover temporary file is removed by the next process to open the
//! store once the crashed one is gone).

use std::io;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use sha2::{Digest, Sha256};
use tokio::io::AsyncWriteExt;

#[derive(Debug, Clone)]
pub struct BlobStore {
    root: PathBuf,
    tmp: Arc<TempDir>,
}

/// A blob once it is durable on disk.
#[derive(Debug, Clone)]
pub struct StoredBlob {
    pub sha256: String,
    pub size: u64,
    pub path: PathBuf,
}

/// This process's folder for temporary files, `<root>/tmp/<random>/`, with a lock file
/// held for as long as the store is open. Another process opening the same store sees
/// the lock and leaves the folder alone; once the process is gone (even killed) the lock
/// is free and the next store to open removes the folder with its leftovers.
#[derive(Debug)]
struct TempDir {
    path: PathBuf,
    _lock: std::fs::File,
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

const LOCK_FILE: &str = ".owner.lock";
/// Temporary files directly in `tmp/` (the layout before per-process folders) older
/// than this are removed.
const LOOSE_TEMP_MAX_AGE: Duration = Duration::from_secs(3600);

/// A temporary folder of a process that is no longer running: its lock file can be
/// locked (or it has none and is old enough to be an interrupted creation).
fn is_abandoned(dir: &Path) -> bool {
    match std::fs::File::open(dir.join(LOCK_FILE)) {
        Ok(f) => f.try_lock().is_ok(),
        Err(_) => older_than(dir, Duration::from_secs(60)),
    }
}

fn older_than(path: &Path, age: Duration) -> bool {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.elapsed().ok())
        .is_some_and(|e| e > age)
}

impl BlobStore {
    /// Use (creating if missing) `root` for blobs. Leftovers of interrupted uploads of
    /// processes that are gone are removed; those of running processes (a server beside
    /// a worker) are not.
    pub fn open(root: impl Into<PathBuf>) -> io::Result<Self> {
        let root = root.into();
        let tmp_root = root.join("tmp");
        std::fs::create_dir_all(&tmp_root)?;
        for entry in std::fs::read_dir(&tmp_root)? {
            let entry = entry?;
            let path = entry.path();
            let stale = if entry.file_type()?.is_dir() {
                is_abandoned(&path)
            } else {
                older_than(&path, LOOSE_TEMP_MAX_AGE)
            };
            if stale {
                let removed = if path.is_dir() {
                    std::fs::remove_dir_all(&path)
                } else {
                    std::fs::remove_file(&path)
                };
                match removed {
                    Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
                    _ => {}
                }
            }
        }
        let path = tmp_root.join(uuid::Uuid::new_v4().to_string());
        std::fs::create_dir(&path)?;
        let lock = std::fs::File::create(path.join(LOCK_FILE))?;
        lock.try_lock().map_err(io::Error::from)?;
        Ok(Self {
            root,
            tmp: Arc::new(TempDir { path, _lock: lock }),
        })
    }

    /// This process's folder for temporary files.
    pub fn temp_dir(&self) -> &Path {
        &self.tmp.path
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where the blob with this sha256 (hex) lives.
    pub fn path_of(&self, sha256: &str) -> PathBuf {
        let prefix = sha256.get(..2).unwrap_or("xx");
        self.root.join(prefix).join(sha256)
    }

    /// Start writing a new blob.
    pub async fn writer(&self) -> io::Result<BlobWriter> {
        let tmp_path = self.tmp.path.join(format!("{}.part", uuid::Uuid::new_v4()));
        let file = tokio::fs::File::create(&tmp_path).await?;
        Ok(BlobWriter {
            file: Some(file),
            _tmp: self.tmp.clone(),
            tmp_path,
            hasher: Sha256::new(),
            size: 0,
        })
    }

    /// Store `bytes` as one blob.
    pub async fn put(&self, bytes: &[u8]) -> io::Result<StoredBlob> {
        let mut w = self.writer().await?;
        w.write(bytes).await?;
        w.finish(self).await
    }

    /// Remove a blob file (after its last row was purged).
    pub async fn remove(&self, sha256: &str) -> io::Result<()> {
        match tokio::fs::remove_file(self.path_of(sha256)).await {
            Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }
}

/// A blob being written; dropped without `finish`, its temporary file is removed.
pub struct BlobWriter {
    file: Option<tokio::fs::File>,
    /// Keeps the temporary folder (and its lock) while the writer lives.
    _tmp: Arc<TempDir>,
    tmp_path: PathBuf,
    hasher: Sha256,
    size: u64,
}

impl BlobWriter {
    pub async fn write(&mut self, chunk: &[u8]) -> io::Result<()> {
        let file = self.file.as_mut().expect("writer used after finish");
        file.write_all(chunk).await?;
        self.hasher.update(chunk);
        self.size += chunk.len() as u64;
        Ok(())
    }

    /// Hand everything written so far to the OS, so the temporary file can be read
    /// (tokio writes in the background until flushed).
    pub async fn flush(&mut self) -> io::Result<()> {
        self.file
            .as_mut()
            .expect("writer used after finish")
            .flush()
            .await
    }

    /// Bytes written so far.
    pub fn size(&self) -> u64 {
        self.size
    }

    /// The temporary file, readable once everything is written (to parse before commit).
    pub fn temp_path(&self) -> &Path {
        &self.tmp_path
    }

    /// fsync the data, move it to its content address and fsync the directory.
    pub async fn finish(mut self, store: &BlobStore) -> io::Result<StoredBlob> {
        let mut file = self.file.take().expect("finish called twice");
        file.flush().await?;
        file.sync_all().await?;
        drop(file);
        let sha256 = hex::encode(std::mem::take(&mut self.hasher).finalize());
        let path = store.path_of(&sha256);
        let dir = path
            .parent()
            .expect("blob paths have a parent")
            .to_path_buf();
        tokio::fs::create_dir_all(&dir).await?;
        if tokio::fs::try_exists(&path).await? {
            // Same content stored before: keep the existing file.
            tokio::fs::remove_file(&self.tmp_path).await?;
        } else {
            tokio::fs::rename(&self.tmp_path, &path).await?;
            tokio::fs::File::open(&dir).await?.sync_all().await?;
        }
        Ok(StoredBlob {
            sha256,
            size: self.size,
            path,
        })
    }
}

impl Drop for BlobWriter {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp_path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn blobs_are_addressed_by_content_and_partial_writes_vanish() {
        let dir = tempfile::tempdir().unwrap();
        let store = BlobStore::open(dir.path().join("blobs")).unwrap();
        let a = store.put(b"hello").await.unwrap();
        assert_eq!(
            a.sha256,
            "2cf24dba5fb0a30e26e83b2ac5b9e29e1b161e5c1fa7425e73043362938b9824"
        );
        assert_eq!(std::fs::read(&a.path).unwrap(), b"hello");
        let b = store.put(b"hello").await.unwrap();
        assert_eq!(a.path, b.path);

        let mut w = store.writer().await.unwrap();
        w.write(b"half").await.unwrap();
        w.flush().await.unwrap();
        let tmp = w.temp_path().to_path_buf();
        assert_eq!(std::fs::read(&tmp).unwrap(), b"half");
        drop(w);
        assert!(!tmp.exists());
    }

    #[tokio::test]
    async fn opening_the_store_again_keeps_a_running_writer_and_clears_dead_ones() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("blobs");
        let server = BlobStore::open(&root).unwrap();
        let mut upload = server.writer().await.unwrap();
        upload.write(b"first half ").await.unwrap();
        upload.flush().await.unwrap();
        // What a crashed process leaves: a folder whose lock nobody holds, a part file.
        let dead = root.join("tmp").join("crashed-process");
        std::fs::create_dir_all(&dead).unwrap();
        std::fs::write(dead.join(LOCK_FILE), b"").unwrap();
        std::fs::write(dead.join("x.part"), b"partial").unwrap();

        // A second store on the same folder, as `capgrasp worker` opens it.
        let worker = BlobStore::open(&root).unwrap();
        assert!(!dead.exists(), "a dead process's leftovers are removed");
        assert!(upload.temp_path().exists(), "a running upload is kept");
        upload.write(b"second half").await.unwrap();
        let blob = upload.finish(&server).await.unwrap();
        assert_eq!(
            std::fs::read(&blob.path).unwrap(),
            b"first half second half"
        );

        // Dropping a store removes its own folder only.
        let worker_tmp = worker.temp_dir().to_path_buf();
        drop(worker);
        assert!(!worker_tmp.exists());
        assert!(server.temp_dir().exists());
    }
}
