//! A zarrs storage adapter over an LMDB environment (the trifinger_rl_datasets v1 container).
//!
//! LMDB keys are the Zarr keys (`.zgroup`, `observations/.zarray`, `observations/0.0`, ...) and
//! values are the raw Zarr v2 files. Reads borrow from LMDB's memory map and copy one compressed
//! chunk at a time, so the store is never copied into memory as a whole.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock, Weak};

use heed::types::Bytes as RawBytes;
use heed::{Database, Env, EnvFlags, EnvOpenOptions, WithoutTls};
use zarrs::storage::byte_range::ByteRangeIterator;
use zarrs::storage::{
    Bytes, MaybeBytesIterator, OffsetBytesIterator, ReadableStorageTraits, StorageError, StoreKey,
    StorePrefix, WritableStorageTraits,
};

use crate::error::{Result, SiftError};

/// LMDB's magic number in each meta page.
const LMDB_MAGIC: u32 = 0xBEEF_C0DE;
/// Size of the page header that precedes the meta record.
const PAGE_HEADER_BYTES: usize = 16;
/// Offsets inside a meta page on 64-bit builds (see `MDB_meta` in mdb.c).
const META_MAGIC_OFFSET: usize = PAGE_HEADER_BYTES;
const META_PAGE_SIZE_OFFSET: usize = PAGE_HEADER_BYTES + 24;
const META_LAST_PAGE_OFFSET: usize = PAGE_HEADER_BYTES + 120;
const META_TXN_ID_OFFSET: usize = PAGE_HEADER_BYTES + 128;

/// The name of the LMDB data file inside an environment directory.
pub const DATA_FILE: &str = "data.mdb";

fn lmdb_err(path: &Path, message: impl std::fmt::Display) -> SiftError {
    SiftError::Lmdb {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

fn read_u32(buf: &[u8], at: usize) -> Option<u32> {
    buf.get(at..at + 4)
        .and_then(|b| b.try_into().ok())
        .map(u32::from_le_bytes)
}

fn read_u64(buf: &[u8], at: usize) -> Option<u64> {
    buf.get(at..at + 8)
        .and_then(|b| b.try_into().ok())
        .map(u64::from_le_bytes)
}

/// Checks the meta pages of `data.mdb` before it is memory-mapped.
///
/// LMDB trusts its file: a truncated `data.mdb` makes it touch pages past the end of the map,
/// which is a SIGBUS, not an error. Reading the two meta pages first turns that into a clear
/// message naming the file.
pub fn check_data_file(dir: &Path) -> Result<u64> {
    let path = dir.join(DATA_FILE);
    let mut file = File::open(&path).map_err(|e| SiftError::io(&path, "opening", e))?;
    let file_len = file
        .metadata()
        .map_err(|e| SiftError::io(&path, "reading metadata of", e))?
        .len();
    let mut head = vec![0u8; 2 * 65536];
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) => return Err(SiftError::io(&path, "reading", e)),
        }
    }
    head.truncate(got);
    if read_u32(&head, META_MAGIC_OFFSET) != Some(LMDB_MAGIC) {
        return Err(lmdb_err(&path, "not an LMDB data file (bad magic number)"));
    }
    let page_size = read_u32(&head, META_PAGE_SIZE_OFFSET).unwrap_or(0) as usize;
    if !(512..=65536).contains(&page_size) || !page_size.is_power_of_two() {
        return Err(lmdb_err(
            &path,
            format!("corrupt meta page (page size {page_size})"),
        ));
    }
    // Two meta pages; the live one has the larger transaction id.
    let metas = [0, page_size].map(|base| {
        let magic = read_u32(&head, base + META_MAGIC_OFFSET);
        let last = read_u64(&head, base + META_LAST_PAGE_OFFSET);
        let txn = read_u64(&head, base + META_TXN_ID_OFFSET);
        match (magic, last, txn) {
            (Some(LMDB_MAGIC), Some(last), Some(txn)) => Some((txn, last)),
            _ => None,
        }
    });
    let (_, last_page) = metas
        .iter()
        .flatten()
        .max()
        .copied()
        .ok_or_else(|| lmdb_err(&path, "truncated: no valid meta page"))?;
    let needed = last_page
        .checked_add(1)
        .and_then(|p| p.checked_mul(page_size as u64))
        .ok_or_else(|| lmdb_err(&path, format!("corrupt meta page (last page {last_page})")))?;
    if file_len < needed {
        return Err(lmdb_err(
            &path,
            format!("truncated: the file has {file_len} bytes, its meta page needs {needed}"),
        ));
    }
    Ok(file_len)
}

/// An LMDB environment seen as a Zarr store.
pub struct LmdbStore {
    path: PathBuf,
    env: Env<WithoutTls>,
    db: Database<RawBytes, RawBytes>,
    /// Serialises write transactions: the environment runs with `NO_LOCK` (no lock file, as the
    /// official read-only datasets ship without one), so Sift provides the writer exclusion.
    write_lock: Mutex<()>,
}

impl std::fmt::Debug for LmdbStore {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LmdbStore")
            .field("path", &self.path)
            .finish()
    }
}

/// The file behind an open environment: heed allows one environment per path and process, so
/// concurrent readers of one dataset share it, and a replaced file is not mistaken for the old one.
#[derive(Debug, Clone, PartialEq, Eq)]
struct FileIdentity {
    dev: u64,
    ino: u64,
    len: u64,
    mtime_ns: i128,
}

fn identity(path: &Path) -> Result<FileIdentity> {
    use std::os::unix::fs::MetadataExt;
    let m = std::fs::metadata(path).map_err(|e| SiftError::io(path, "reading metadata of", e))?;
    Ok(FileIdentity {
        dev: m.dev(),
        ino: m.ino(),
        len: m.len(),
        mtime_ns: i128::from(m.mtime()) * 1_000_000_000 + i128::from(m.mtime_nsec()),
    })
}

type OpenStores = HashMap<PathBuf, (FileIdentity, Weak<LmdbStore>)>;

fn open_stores() -> &'static Mutex<OpenStores> {
    static OPEN: OnceLock<Mutex<OpenStores>> = OnceLock::new();
    OPEN.get_or_init(|| Mutex::new(HashMap::new()))
}

impl LmdbStore {
    /// Opens an existing environment read-only, after checking its meta pages.
    ///
    /// Readers of the same file in one process share one environment.
    pub fn open(dir: &Path) -> Result<Arc<Self>> {
        let canonical = dir
            .canonicalize()
            .map_err(|e| SiftError::io(dir, "opening", e))?;
        let id = identity(&canonical.join(DATA_FILE))?;
        let mut open = open_stores()
            .lock()
            .map_err(|_| lmdb_err(dir, "the table of open stores is poisoned"))?;
        if let Some((known, weak)) = open.get(&canonical)
            && let Some(store) = weak.upgrade()
        {
            if *known == id {
                return Ok(store);
            }
            return Err(lmdb_err(
                dir,
                "the file changed while another reader still has the old version open",
            ));
        }
        let store = Arc::new(Self::open_uncached(&canonical)?);
        open.insert(canonical, (id, Arc::downgrade(&store)));
        Ok(store)
    }

    fn open_uncached(dir: &Path) -> Result<Self> {
        let file_len = check_data_file(dir)?;
        let mut options = EnvOpenOptions::new().read_txn_without_tls();
        options.max_dbs(1);
        options.map_size(usize::try_from(file_len).unwrap_or(usize::MAX));
        // SAFETY: READ_ONLY | NO_LOCK is LMDB's mode for a read-only medium. Sift never writes
        // this environment, and the meta pages were checked above so that LMDB does not map
        // past the end of a truncated file.
        #[allow(unsafe_code)]
        let env = unsafe {
            options.flags(EnvFlags::READ_ONLY | EnvFlags::NO_LOCK);
            options.open(dir)
        }
        .map_err(|e| lmdb_err(dir, e))?;
        let rtxn = env.read_txn().map_err(|e| lmdb_err(dir, e))?;
        let db = env
            .open_database::<RawBytes, RawBytes>(&rtxn, None)
            .map_err(|e| lmdb_err(dir, e))?
            .ok_or_else(|| lmdb_err(dir, "no main database"))?;
        drop(rtxn);
        Ok(LmdbStore {
            path: dir.to_path_buf(),
            env,
            db,
            write_lock: Mutex::new(()),
        })
    }

    /// Creates a new environment in the empty directory `dir`, sized for `map_size` bytes.
    pub fn create(dir: &Path, map_size: usize) -> Result<Self> {
        let mut options = EnvOpenOptions::new().read_txn_without_tls();
        options.max_dbs(1);
        // Round up to a whole number of 64 KiB; LMDB grows data.mdb as pages are written, so a
        // generous map costs address space, not disk.
        options.map_size(map_size.div_ceil(65536) * 65536);
        // SAFETY: the directory is Sift's own temporary directory, opened by this process only;
        // NO_LOCK is sound because all writes go through `write_lock`. NO_SYNC defers the fsync
        // to `finish`, which calls `force_sync` before the directory is renamed into place.
        #[allow(unsafe_code)]
        let env = unsafe {
            options.flags(EnvFlags::NO_LOCK | EnvFlags::NO_SYNC);
            options.open(dir)
        }
        .map_err(|e| lmdb_err(dir, e))?;
        let mut wtxn = env.write_txn().map_err(|e| lmdb_err(dir, e))?;
        let db = env
            .create_database::<RawBytes, RawBytes>(&mut wtxn, None)
            .map_err(|e| lmdb_err(dir, e))?;
        wtxn.commit().map_err(|e| lmdb_err(dir, e))?;
        Ok(LmdbStore {
            path: dir.to_path_buf(),
            env,
            db,
            write_lock: Mutex::new(()),
        })
    }

    /// Flushes everything to disk, closes the environment and makes the data file readable by
    /// everyone (LMDB creates it owner-only; a dataset is meant to be shared).
    pub fn finish(self) -> Result<()> {
        self.env.force_sync().map_err(|e| lmdb_err(&self.path, e))?;
        let closing = self.env.prepare_for_closing();
        closing.wait();
        let data = self.path.join(DATA_FILE);
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&data, std::fs::Permissions::from_mode(0o644))
            .map_err(|e| SiftError::io(&data, "setting permissions of", e))
    }

    /// All keys, in LMDB's (byte) order.
    pub fn keys(&self) -> Result<Vec<String>> {
        let rtxn = self.env.read_txn().map_err(|e| lmdb_err(&self.path, e))?;
        let mut keys = Vec::new();
        for item in self.db.iter(&rtxn).map_err(|e| lmdb_err(&self.path, e))? {
            let (k, _) = item.map_err(|e| lmdb_err(&self.path, e))?;
            keys.push(String::from_utf8_lossy(k).into_owned());
        }
        Ok(keys)
    }

    /// The value of one key, copied out of the map.
    pub fn get(&self, key: &str) -> Result<Option<Vec<u8>>> {
        let rtxn = self.env.read_txn().map_err(|e| lmdb_err(&self.path, e))?;
        let value = self
            .db
            .get(&rtxn, key.as_bytes())
            .map_err(|e| lmdb_err(&self.path, e))?;
        Ok(value.map(<[u8]>::to_vec))
    }

    /// Stores one value (used for metadata keys).
    pub fn put(&self, key: &str, value: &[u8]) -> Result<()> {
        self.set_bytes(key, value)
            .map_err(|e| lmdb_err(&self.path, e))
    }

    fn get_bytes(&self, key: &StoreKey) -> Result<Option<Bytes>, StorageError> {
        let rtxn = self
            .env
            .read_txn()
            .map_err(|e| StorageError::Other(e.to_string()))?;
        let value = self
            .db
            .get(&rtxn, key.as_str().as_bytes())
            .map_err(|e| StorageError::Other(e.to_string()))?;
        let copy = value.map(Bytes::copy_from_slice);
        if let Some(mapped) = value {
            crate::memory::release_file_pages(mapped);
        }
        Ok(copy)
    }

    /// Runs `change` in one committed write transaction, serialised by `write_lock`.
    fn write(
        &self,
        change: impl FnOnce(&Database<RawBytes, RawBytes>, &mut heed::RwTxn<'_>) -> heed::Result<()>,
    ) -> Result<(), StorageError> {
        let _guard = self
            .write_lock
            .lock()
            .map_err(|_| StorageError::Other("LMDB writer lock poisoned".into()))?;
        let other = |e: heed::Error| StorageError::Other(e.to_string());
        let mut wtxn = self.env.write_txn().map_err(other)?;
        change(&self.db, &mut wtxn).map_err(other)?;
        wtxn.commit().map_err(other)
    }

    fn set_bytes(&self, key: &str, value: &[u8]) -> Result<(), StorageError> {
        self.write(|db, wtxn| db.put(wtxn, key.as_bytes(), value))
    }
}

impl ReadableStorageTraits for LmdbStore {
    fn get_partial_many<'a>(
        &'a self,
        key: &StoreKey,
        byte_ranges: ByteRangeIterator<'a>,
    ) -> Result<MaybeBytesIterator<'a>, StorageError> {
        let Some(data) = self.get_bytes(key)? else {
            return Ok(None);
        };
        let len = data.len() as u64;
        Ok(Some(Box::new(byte_ranges.map(move |range| {
            let start = range.start(len);
            let end = range.end(len);
            if end > len || start > end {
                Err(zarrs::storage::byte_range::InvalidByteRangeError::new(range, len).into())
            } else {
                // Both bounds are at most `len`, which came from a slice length.
                Ok(data.slice(start as usize..end as usize))
            }
        }))))
    }

    fn size_key(&self, key: &StoreKey) -> Result<Option<u64>, StorageError> {
        Ok(self.get_bytes(key)?.map(|b| b.len() as u64))
    }

    fn supports_get_partial(&self) -> bool {
        false
    }
}

impl WritableStorageTraits for LmdbStore {
    fn set(&self, key: &StoreKey, value: Bytes) -> Result<(), StorageError> {
        self.set_bytes(key.as_str(), &value)
    }

    fn set_partial_many(
        &self,
        _key: &StoreKey,
        _offset_values: OffsetBytesIterator,
    ) -> Result<(), StorageError> {
        Err(StorageError::Unsupported(
            "partial writes into an LMDB store".into(),
        ))
    }

    fn erase(&self, key: &StoreKey) -> Result<(), StorageError> {
        self.write(|db, wtxn| db.delete(wtxn, key.as_str().as_bytes()).map(|_| ()))
    }

    fn supports_set_partial(&self) -> bool {
        false
    }

    fn erase_prefix(&self, _prefix: &StorePrefix) -> Result<(), StorageError> {
        Err(StorageError::Unsupported(
            "erasing a prefix of an LMDB store".into(),
        ))
    }
}
