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

/// Offset of the main database's record (`mm_dbs[MAIN_DBI]`) inside a meta page.
const META_MAIN_DB_OFFSET: usize = PAGE_HEADER_BYTES + 72;
/// Offsets inside an `MDB_db` record.
const DB_DEPTH_OFFSET: usize = 6;
const DB_ENTRIES_OFFSET: usize = 32;
const DB_ROOT_OFFSET: usize = 40;
/// Page flags.
const P_BRANCH: u16 = 0x01;
const P_LEAF: u16 = 0x02;
const P_OVERFLOW: u16 = 0x04;
/// Node flag: the value lives in overflow pages.
const F_BIGDATA: u16 = 0x01;
/// Size of a node header (`mn_lo, mn_hi, mn_flags, mn_ksize`).
const NODE_HEADER_BYTES: usize = 8;
/// LMDB's "no page" (an empty database's root).
const P_INVALID: u64 = u64::MAX;
/// LMDB's own limit on the depth of a B-tree is far lower; anything deeper is corrupt.
const MAX_TREE_DEPTH: u16 = 64;

/// What the live meta page says.
#[derive(Debug, Clone, Copy)]
struct Meta {
    page_size: usize,
    last_page: u64,
    root: u64,
    depth: u16,
    entries: u64,
}

fn read_u16(buf: &[u8], at: usize) -> Option<u16> {
    buf.get(at..at + 2)
        .and_then(|b| b.try_into().ok())
        .map(u16::from_le_bytes)
}

/// Checks the meta pages and the whole B-tree of `data.mdb` before it is memory-mapped.
///
/// LMDB trusts its file: a truncated `data.mdb` makes it touch pages past the end of the map
/// (a SIGBUS), and a flipped bit in a branch or leaf page sends it to a wild page number or
/// offset (a SIGSEGV), not an error. Reading the two meta pages and walking every branch and
/// leaf page (headers, node offsets, child and overflow page numbers, value sizes, the entry
/// count) first turns all of that into a clear message naming the file and the page. It reads
/// only the tree pages and the first page of each overflow run: a few hundred kilobytes for a
/// dataset of gigabytes.
pub fn check_data_file(dir: &Path) -> Result<u64> {
    let path = dir.join(DATA_FILE);
    let file = File::open(&path).map_err(|e| SiftError::io(&path, "opening", e))?;
    let file_len = file
        .metadata()
        .map_err(|e| SiftError::io(&path, "reading metadata of", e))?
        .len();
    let meta = read_meta(&path, &file, file_len)?;
    check_tree(&path, &file, &meta)?;
    Ok(file_len)
}

fn read_meta(path: &Path, mut file: &File, file_len: u64) -> Result<Meta> {
    let mut head = vec![0u8; 2 * 65536];
    let mut got = 0;
    while got < head.len() {
        match file.read(&mut head[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) => return Err(SiftError::io(path, "reading", e)),
        }
    }
    head.truncate(got);
    if read_u32(&head, META_MAGIC_OFFSET) != Some(LMDB_MAGIC) {
        return Err(lmdb_err(path, "not an LMDB data file (bad magic number)"));
    }
    let page_size = read_u32(&head, META_PAGE_SIZE_OFFSET).unwrap_or(0) as usize;
    if !(512..=65536).contains(&page_size) || !page_size.is_power_of_two() {
        return Err(lmdb_err(
            path,
            format!("corrupt meta page (page size {page_size})"),
        ));
    }
    // Two meta pages; the live one has the larger transaction id.
    let metas = [0, page_size].map(|base| {
        let magic = read_u32(&head, base + META_MAGIC_OFFSET);
        let last = read_u64(&head, base + META_LAST_PAGE_OFFSET);
        let txn = read_u64(&head, base + META_TXN_ID_OFFSET);
        let db = base + META_MAIN_DB_OFFSET;
        let root = read_u64(&head, db + DB_ROOT_OFFSET);
        let depth = read_u16(&head, db + DB_DEPTH_OFFSET);
        let entries = read_u64(&head, db + DB_ENTRIES_OFFSET);
        match (magic, last, txn, root, depth, entries) {
            (Some(LMDB_MAGIC), Some(last), Some(txn), Some(root), Some(depth), Some(entries)) => {
                Some((txn, last, root, depth, entries))
            }
            _ => None,
        }
    });
    let (_, last_page, root, depth, entries) = metas
        .iter()
        .flatten()
        .max()
        .copied()
        .ok_or_else(|| lmdb_err(path, "truncated: no valid meta page"))?;
    let needed = last_page
        .checked_add(1)
        .and_then(|p| p.checked_mul(page_size as u64))
        .ok_or_else(|| lmdb_err(path, format!("corrupt meta page (last page {last_page})")))?;
    if file_len < needed {
        return Err(lmdb_err(
            path,
            format!("truncated: the file has {file_len} bytes, its meta page needs {needed}"),
        ));
    }
    Ok(Meta {
        page_size,
        last_page,
        root,
        depth,
        entries,
    })
}

/// Walks the main database's B-tree from its root (see [`check_data_file`]).
fn check_tree(path: &Path, file: &File, meta: &Meta) -> Result<()> {
    use std::os::unix::fs::FileExt;
    if meta.root == P_INVALID {
        return if meta.entries == 0 {
            Ok(())
        } else {
            Err(lmdb_err(path, "corrupt meta page (entries without a root)"))
        };
    }
    if meta.depth == 0 || meta.depth > MAX_TREE_DEPTH {
        return Err(lmdb_err(
            path,
            format!("corrupt meta page (tree depth {})", meta.depth),
        ));
    }
    let ps = meta.page_size;
    let mut page = vec![0u8; ps];
    let mut first = [0u8; PAGE_HEADER_BYTES];
    let mut seen = std::collections::HashSet::new();
    let mut leaf_entries = 0u64;
    // (page number, its level: 1 = the root)
    let mut stack = vec![(meta.root, 1u16)];
    let bad = |pgno: u64, what: String| lmdb_err(path, format!("corrupt page {pgno}: {what}"));
    let in_file = |pgno: u64| pgno >= 2 && pgno <= meta.last_page;
    while let Some((pgno, level)) = stack.pop() {
        if !in_file(pgno) {
            return Err(lmdb_err(
                path,
                format!(
                    "corrupt tree: page number {pgno} outside 2..={}",
                    meta.last_page
                ),
            ));
        }
        if !seen.insert(pgno) {
            return Err(bad(pgno, "reached twice (a cycle)".into()));
        }
        file.read_exact_at(&mut page, pgno * ps as u64)
            .map_err(|e| SiftError::io(path, "reading", e))?;
        if read_u64(&page, 0) != Some(pgno) {
            return Err(bad(pgno, "its header names another page".into()));
        }
        let flags = read_u16(&page, 10).unwrap_or(0);
        let lower = usize::from(read_u16(&page, 12).unwrap_or(0));
        let upper = usize::from(read_u16(&page, 14).unwrap_or(0));
        let is_leaf = match flags & !0x10 {
            P_BRANCH => false,
            P_LEAF => true,
            other => return Err(bad(pgno, format!("page flags {other:#x}"))),
        };
        if is_leaf != (level == meta.depth) {
            return Err(bad(
                pgno,
                format!(
                    "a {} at level {level} of a tree of depth {}",
                    if is_leaf { "leaf" } else { "branch" },
                    meta.depth
                ),
            ));
        }
        if lower < PAGE_HEADER_BYTES
            || lower > upper
            || upper > ps
            || !(lower - PAGE_HEADER_BYTES).is_multiple_of(2)
        {
            return Err(bad(pgno, format!("free-space bounds {lower}..{upper}")));
        }
        let n_keys = (lower - PAGE_HEADER_BYTES) / 2;
        if n_keys == 0 {
            return Err(bad(pgno, "no keys".into()));
        }
        for k in 0..n_keys {
            let off = usize::from(read_u16(&page, PAGE_HEADER_BYTES + 2 * k).unwrap_or(0));
            if off < upper || off + NODE_HEADER_BYTES > ps {
                return Err(bad(pgno, format!("node {k} at offset {off}")));
            }
            let lo = u64::from(read_u16(&page, off).unwrap_or(0));
            let hi = u64::from(read_u16(&page, off + 2).unwrap_or(0));
            let node_flags = read_u16(&page, off + 4).unwrap_or(0);
            let key_len = usize::from(read_u16(&page, off + 6).unwrap_or(0));
            let data_at = off + NODE_HEADER_BYTES + key_len;
            if data_at > ps {
                return Err(bad(
                    pgno,
                    format!("node {k}: key of {key_len} bytes runs off the page"),
                ));
            }
            if !is_leaf {
                let child = lo | (hi << 16) | (u64::from(node_flags) << 32);
                stack.push((child, level + 1));
                continue;
            }
            leaf_entries += 1;
            let data_len = lo | (hi << 16);
            if node_flags & F_BIGDATA == 0 {
                if node_flags != 0 {
                    return Err(bad(pgno, format!("node {k}: flags {node_flags:#x}")));
                }
                if data_at as u64 + data_len > ps as u64 {
                    return Err(bad(
                        pgno,
                        format!("node {k}: value of {data_len} bytes runs off the page"),
                    ));
                }
                continue;
            }
            if node_flags != F_BIGDATA {
                return Err(bad(pgno, format!("node {k}: flags {node_flags:#x}")));
            }
            let overflow = read_u64(&page, data_at)
                .filter(|_| data_at + 8 <= ps)
                .ok_or_else(|| {
                    bad(
                        pgno,
                        format!("node {k}: overflow page number runs off the page"),
                    )
                })?;
            if !in_file(overflow) {
                return Err(bad(
                    pgno,
                    format!("node {k}: overflow page {overflow} outside the file"),
                ));
            }
            file.read_exact_at(&mut first, overflow * ps as u64)
                .map_err(|e| SiftError::io(path, "reading", e))?;
            let pages = u64::from(read_u32(&first, 12).unwrap_or(0));
            let ok = read_u64(&first, 0) == Some(overflow)
                && read_u16(&first, 10).map(|f| f & !0x10) == Some(P_OVERFLOW)
                && pages >= 1
                && overflow + pages - 1 <= meta.last_page
                && PAGE_HEADER_BYTES as u64 + data_len <= pages * ps as u64;
            if !ok {
                return Err(bad(
                    overflow,
                    format!(
                        "overflow run of {pages} pages does not hold the {data_len}-byte value of page {pgno} node {k}"
                    ),
                ));
            }
        }
    }
    if leaf_entries != meta.entries {
        return Err(lmdb_err(
            path,
            format!(
                "corrupt tree: {leaf_entries} entries, the meta page says {}",
                meta.entries
            ),
        ));
    }
    Ok(())
}

/// An LMDB environment seen as a Zarr store.
pub struct LmdbStore {
    path: PathBuf,
    env: Env<WithoutTls>,
    db: Database<RawBytes, RawBytes>,
    /// Serialises write transactions: the environment runs with `NO_LOCK` (no lock file, as the
    /// official read-only datasets ship without one), so Sift provides the writer exclusion.
    write_lock: Arc<Mutex<()>>,
    /// The thread writing the previous window of staged values (one at a time, in order).
    flusher: Mutex<Option<std::thread::JoinHandle<Result<()>>>>,
    /// Values set but not yet written (a created store stages its writes): written in key order
    /// by [`LmdbStore::flush_staged`], so the file's page layout does not depend on which thread
    /// finished its chunk first and the same data gives the same bytes.
    staged: Mutex<std::collections::BTreeMap<String, Bytes>>,
    /// Whether `set` stages (created stores) or writes at once.
    stage_writes: bool,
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
            write_lock: Arc::new(Mutex::new(())),
            flusher: Mutex::new(None),
            staged: Mutex::new(std::collections::BTreeMap::new()),
            stage_writes: false,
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
            write_lock: Arc::new(Mutex::new(())),
            flusher: Mutex::new(None),
            staged: Mutex::new(std::collections::BTreeMap::new()),
            stage_writes: true,
        })
    }

    /// Hands every staged value to a writer thread that writes them in key order, in one
    /// transaction, after the previous window's (so encoding the next window overlaps the
    /// write). An error of the previous window's write is returned here, of the last by
    /// [`LmdbStore::finish`].
    pub fn flush_staged(&self) -> Result<()> {
        let staged = std::mem::take(
            &mut *self
                .staged
                .lock()
                .map_err(|_| lmdb_err(&self.path, "the staging table is poisoned"))?,
        );
        self.join_flusher()?;
        if staged.is_empty() {
            return Ok(());
        }
        let (env, db, lock, path) = (
            self.env.clone(),
            self.db,
            self.write_lock.clone(),
            self.path.clone(),
        );
        let handle = std::thread::Builder::new()
            .name("sift-lmdb-writer".into())
            .spawn(move || -> Result<()> {
                let _guard = lock
                    .lock()
                    .map_err(|_| lmdb_err(&path, "LMDB writer lock poisoned"))?;
                let mut wtxn = env.write_txn().map_err(|e| lmdb_err(&path, e))?;
                for (k, v) in &staged {
                    db.put(&mut wtxn, k.as_bytes(), v)
                        .map_err(|e| lmdb_err(&path, format!("{k}: {e}")))?;
                }
                wtxn.commit().map_err(|e| lmdb_err(&path, e))
            })
            .map_err(|e| SiftError::io(&self.path, "starting the writer thread for", e))?;
        *self
            .flusher
            .lock()
            .map_err(|_| lmdb_err(&self.path, "the writer table is poisoned"))? = Some(handle);
        Ok(())
    }

    /// Waits for the writer thread, if one runs, and returns its result.
    fn join_flusher(&self) -> Result<()> {
        let handle = self
            .flusher
            .lock()
            .map_err(|_| lmdb_err(&self.path, "the writer table is poisoned"))?
            .take();
        match handle {
            Some(h) => h
                .join()
                .map_err(|_| lmdb_err(&self.path, "the writer thread panicked"))?,
            None => Ok(()),
        }
    }

    /// Flushes everything to disk, closes the environment and makes the data file readable by
    /// everyone (LMDB creates it owner-only; a dataset is meant to be shared).
    pub fn finish(self) -> Result<()> {
        self.flush_staged()?;
        self.join_flusher()?;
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
        if self.stage_writes {
            let staged = self
                .staged
                .lock()
                .map_err(|_| StorageError::Other("the staging table is poisoned".into()))?;
            if let Some(v) = staged.get(key.as_str()) {
                return Ok(Some(v.clone()));
            }
        }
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
        if self.stage_writes {
            self.staged
                .lock()
                .map_err(|_| StorageError::Other("the staging table is poisoned".into()))?
                .insert(key.as_str().to_string(), value);
            return Ok(());
        }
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
