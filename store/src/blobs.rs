//! Content-addressed blob files: `<root>/<sha[0..2]>/<sha>`. A blob is written to a
//! temporary file, fsynced and renamed into place before any row points at it, so a
//! crash leaves either the whole file or nothing.

use std::io;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use tokio::io::AsyncWriteExt;

#[derive(Debug, Clone)]
pub struct BlobStore {
    root: PathBuf,
}

/// A blob once it is durable on disk.
#[derive(Debug, Clone)]
pub struct StoredBlob {
    pub sha256: String,
    pub size: u64,
    pub path: PathBuf,
}

impl BlobStore {
    /// Use (creating if missing) `root` for blobs; leftovers of interrupted uploads are
    /// removed.
    pub fn open(root: impl Into<PathBuf>) -> io::Result<Self> {
        let root = root.into();
        let tmp = root.join("tmp");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp)?;
        }
        std::fs::create_dir_all(&tmp)?;
        Ok(Self { root })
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
        let tmp_path = self
            .root
            .join("tmp")
            .join(format!("{}.part", uuid::Uuid::new_v4()));
        let file = tokio::fs::File::create(&tmp_path).await?;
        Ok(BlobWriter {
            file: Some(file),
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
}
