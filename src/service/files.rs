//! Run files: where a run's MCAP file lives once it is recorded (issue 21, item 1).
//!
//! - [`LocalFiles`], the embedded default: the data folder's `runs/`. The worker records
//!   into the file it serves.
//! - [`ObjectFiles`] (`--store s3://bucket/prefix`, `gs://…`, `az://…`): a bucket that every
//!   node shares. The worker records into a spool file in its data folder and uploads it
//!   while the run goes, as a multipart upload: each time `part_size` more bytes are final
//!   (the recorder closes a chunk at least every second, [`McapRecorder::with_closed`]), they
//!   go up as the next part, and the upload's id and parts are written beside the object
//!   (`<id>.mcap.upload`). At the run's end the rest goes up and the upload is completed
//!   into `<id>.mcap`; only then is the run recorded as ended, so any node that finds a run
//!   ended finds its file. A worker that dies leaves its closed parts in the bucket: the node
//!   that finds its lease expired completes the upload from that record and repairs the
//!   file, so it opens in standard readers (`sink::repair`).
//!
//! Both sides of [`RunFiles`] are blocking, like the run store, except `open_range`, which
//! streams a download. The object store's requests run on a runtime of its own, so workers,
//! the reaper and HTTP handlers can all wait on them.
//!
//! [`McapRecorder::with_closed`]: crate::sink::mcap::McapRecorder::with_closed

use axum::body::Bytes;
use futures_util::StreamExt;
use futures_util::future::BoxFuture;
use futures_util::stream::BoxStream;
use object_store::multipart::{MultipartStore, PartId};
use object_store::path::Path as Key;
use object_store::{GetOptions, GetRange, ObjectStore, ObjectStoreExt, PutPayload};
use std::collections::{BTreeMap, HashSet};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A run file's size and a validator that changes whenever its bytes do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileMeta {
    pub len: u64,
    /// ASCII, no quotes: the local file's length and mtime, or the object's ETag.
    pub version: String,
}

/// A download's body.
pub type ByteStream = BoxStream<'static, std::io::Result<Bytes>>;

/// The upload of a run that is being recorded (a no-op for local files).
pub trait Upload: Send {
    /// The recorder has finished the file: publish all of it as the run's file. Returns once
    /// it can be read from every node.
    fn finish(self: Box<Self>) -> Result<(), String>;
    /// The run's end is not this worker's to record (its lease was lost): stop uploading and
    /// leave what is in the bucket for the node that took the run over.
    fn abandon(self: Box<Self>);
}

/// Where run files live. See the module docs.
pub trait RunFiles: Send + Sync {
    /// `local folder …` or the store's URL.
    fn describe(&self) -> String;
    /// The local file a worker records run `id` into.
    fn spool(&self, id: &str) -> PathBuf;
    /// Starts publishing run `id` while it is recorded into `spool(id)`; `closed` is the
    /// recorder's count of final bytes.
    fn begin(&self, id: &str, closed: Arc<AtomicU64>) -> Result<Box<dyn Upload>, String>;
    /// The run's file, if it has one.
    fn meta(&self, id: &str) -> Result<Option<FileMeta>, String>;
    /// Whether the run has a file (false when that cannot be told).
    fn exists(&self, id: &str) -> bool {
        matches!(self.meta(id), Ok(Some(_)))
    }
    /// Bytes `range` of the run's file.
    fn open_range(
        &self,
        id: &str,
        range: Range<u64>,
    ) -> BoxFuture<'static, Result<ByteStream, String>>;
    /// The whole file (None: it has none).
    fn read(&self, id: &str) -> Result<Option<Vec<u8>>, String>;
    /// Removes the run's file and anything kept for it; no error when there is none.
    fn delete(&self, id: &str) -> Result<(), String>;
    /// Every run file's size, by run id (retention's `max_disk` counts these).
    fn sizes(&self) -> Result<BTreeMap<String, u64>, String>;
    /// Makes the file of a run whose writer died readable: completes what it uploaded and
    /// rewrites the file up to its last complete chunk with summary and footer (`run` is
    /// the `run` metadata to add). None when there was nothing to repair.
    fn repair(
        &self,
        id: &str,
        run: &BTreeMap<String, String>,
    ) -> Result<Option<crate::sink::repair::Repaired>, String>;
}

/// Opens the run files `--store` names (None: the data folder's `runs/`).
pub fn open(
    store: Option<&str>,
    runs_dir: &Path,
    part_size: u64,
) -> Result<Box<dyn RunFiles>, String> {
    match store {
        None => Ok(Box::new(LocalFiles {
            dir: runs_dir.to_path_buf(),
        })),
        Some(url) => Ok(Box::new(ObjectFiles::open(url, runs_dir, part_size)?)),
    }
}

// ---------------------------------------------------------------------------------------
// Local folder

/// The data folder's `runs/`: the recorder writes the file that is served.
pub struct LocalFiles {
    pub dir: PathBuf,
}

struct NoUpload;

impl Upload for NoUpload {
    fn finish(self: Box<Self>) -> Result<(), String> {
        Ok(())
    }
    fn abandon(self: Box<Self>) {}
}

impl RunFiles for LocalFiles {
    fn describe(&self) -> String {
        format!("local folder {}", self.dir.display())
    }

    fn spool(&self, id: &str) -> PathBuf {
        self.dir.join(format!("{id}.mcap"))
    }

    fn begin(&self, _id: &str, _closed: Arc<AtomicU64>) -> Result<Box<dyn Upload>, String> {
        Ok(Box::new(NoUpload))
    }

    fn meta(&self, id: &str) -> Result<Option<FileMeta>, String> {
        match std::fs::metadata(self.spool(id)) {
            Ok(m) => {
                let mtime = m
                    .modified()
                    .ok()
                    .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
                    .map_or(0, |d| d.as_nanos());
                Ok(Some(FileMeta {
                    len: m.len(),
                    version: format!("{:x}-{mtime:x}", m.len()),
                }))
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("cannot read {}: {e}", self.spool(id).display())),
        }
    }

    fn open_range(
        &self,
        id: &str,
        range: Range<u64>,
    ) -> BoxFuture<'static, Result<ByteStream, String>> {
        let path = self.spool(id);
        Box::pin(async move {
            use tokio::io::{AsyncReadExt, AsyncSeekExt};
            let mut file = tokio::fs::File::open(&path)
                .await
                .map_err(|e| format!("cannot open {}: {e}", path.display()))?;
            file.seek(std::io::SeekFrom::Start(range.start))
                .await
                .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
            let stream = tokio_util::io::ReaderStream::new(file.take(range.end - range.start));
            Ok(stream.boxed())
        })
    }

    fn read(&self, id: &str) -> Result<Option<Vec<u8>>, String> {
        let path = self.spool(id);
        match std::fs::read(&path) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(format!("cannot read {}: {e}", path.display())),
        }
    }

    fn delete(&self, id: &str) -> Result<(), String> {
        remove_if_there(&self.spool(id))
    }

    fn sizes(&self) -> Result<BTreeMap<String, u64>, String> {
        let entries = std::fs::read_dir(&self.dir)
            .map_err(|e| format!("cannot list {}: {e}", self.dir.display()))?;
        Ok(entries
            .filter_map(|e| {
                let e = e.ok()?;
                let name = e.file_name().into_string().ok()?;
                let id = name.strip_suffix(".mcap")?.to_string();
                let m = e.metadata().ok().filter(|m| m.is_file())?;
                Some((id, m.len()))
            })
            .collect())
    }

    fn repair(
        &self,
        id: &str,
        run: &BTreeMap<String, String>,
    ) -> Result<Option<crate::sink::repair::Repaired>, String> {
        let path = self.spool(id);
        if !path.exists() {
            return Ok(None);
        }
        crate::sink::repair::repair(&path, run)
    }
}

fn remove_if_there(path: &Path) -> Result<(), String> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(format!("cannot remove {}: {e}", path.display()))
        }
        _ => Ok(()),
    }
}

// ---------------------------------------------------------------------------------------
// Object store

/// What the object-store backends implement that sphonic uses.
trait Bucket: ObjectStore + MultipartStore {}
impl<T: ObjectStore + MultipartStore> Bucket for T {}

/// How long the start-up check waits for the bucket (its client retries meanwhile).
const START_CHECK_TIMEOUT: Duration = Duration::from_secs(20);

/// S3's smallest part but the last; GCS and Azure take it too.
pub const MIN_PART_SIZE: u64 = 5 << 20;

/// Run files in a bucket. See the module docs.
pub struct ObjectFiles {
    url: String,
    bucket: Arc<dyn Bucket>,
    prefix: Key,
    spool_dir: PathBuf,
    part_size: u64,
    io: Io,
    /// Runs known to have a file (it does not come back once there until deleted).
    known: Mutex<HashSet<String>>,
}

/// The runtime the store's requests run on; shut down without waiting, so that dropping
/// the service inside an async context is allowed.
struct Io(Option<tokio::runtime::Runtime>);

impl Io {
    fn handle(&self) -> &tokio::runtime::Handle {
        self.0.as_ref().expect("runtime until drop").handle()
    }

    /// Runs `f` on the store's runtime and waits for it (from any thread, async or not).
    fn wait<T: Send + 'static>(
        &self,
        f: impl std::future::Future<Output = T> + Send + 'static,
    ) -> T {
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        self.handle().spawn(async move {
            let _ = tx.send(f.await);
        });
        rx.recv()
            .expect("the store's runtime runs until the store is dropped")
    }
}

impl Drop for Io {
    fn drop(&mut self) {
        if let Some(rt) = self.0.take() {
            rt.shutdown_background();
        }
    }
}

/// What is kept beside the object while it is uploaded: enough to complete the upload
/// after its writer died.
#[derive(serde::Serialize, serde::Deserialize, Debug, Default, Clone)]
struct Manifest {
    upload_id: String,
    /// ETag (content id) of each uploaded part, in order.
    parts: Vec<String>,
    /// Bytes the parts hold.
    bytes: u64,
    node: String,
}

fn store_err(what: &str, key: &Key, e: impl std::fmt::Display) -> String {
    format!("object store: {what} {key}: {e}")
}

fn is_not_found(e: &object_store::Error) -> bool {
    matches!(e, object_store::Error::NotFound { .. })
}

impl ObjectFiles {
    /// Opens `url` (`s3://bucket/prefix`, `s3a://`, `gs://`, `az://`, `abfs://`,
    /// `https://` forms of those); credentials, region and endpoint come from the
    /// environment as each cloud's tools read them (`AWS_ACCESS_KEY_ID`,
    /// `AWS_ENDPOINT_URL`, `GOOGLE_SERVICE_ACCOUNT`, `AZURE_STORAGE_ACCOUNT_NAME`, …).
    pub fn open(url: &str, spool_dir: &Path, part_size: u64) -> Result<ObjectFiles, String> {
        let shown = crate::service::store::redact_url(url);
        let parsed = url::Url::parse(url).map_err(|e| {
            format!(
                "--store `{shown}` is not a URL ({e}): give s3://bucket/prefix, gs://… or az://…"
            )
        })?;
        let (scheme, prefix) = object_store::ObjectStoreScheme::parse(&parsed).map_err(|e| {
            format!("--store `{shown}`: {e}; give s3://bucket/prefix, gs://… or az://…")
        })?;
        use object_store::ObjectStoreScheme as S;
        let built: Result<Arc<dyn Bucket>, object_store::Error> = match scheme {
            S::AmazonS3 => object_store::aws::AmazonS3Builder::from_env()
                .with_url(url)
                .build()
                .map(|b| Arc::new(b) as Arc<dyn Bucket>),
            S::GoogleCloudStorage => object_store::gcp::GoogleCloudStorageBuilder::from_env()
                .with_url(url)
                .build()
                .map(|b| Arc::new(b) as Arc<dyn Bucket>),
            S::MicrosoftAzure => object_store::azure::MicrosoftAzureBuilder::from_env()
                .with_url(url)
                .build()
                .map(|b| Arc::new(b) as Arc<dyn Bucket>),
            other => {
                return Err(format!(
                    "--store `{shown}`: {other:?} is not a shared bucket; give s3://, gs:// or \
                     az:// (without --store run files stay in the data folder)"
                ));
            }
        };
        let bucket = built.map_err(|e| format!("--store `{shown}`: {e}"))?;
        let files = Self::with_bucket(url, bucket, prefix, spool_dir, part_size)?;
        files
            .check()
            .map_err(|e| format!("--store `{shown}`: {e}"))?;
        Ok(files)
    }

    /// Lists the prefix once, so that a missing bucket or wrong credentials stop the start
    /// rather than fail the first run.
    fn check(&self) -> Result<(), String> {
        let (bucket, prefix) = (self.bucket.clone(), self.prefix.clone());
        self.io.wait(async move {
            let listed = tokio::time::timeout(
                START_CHECK_TIMEOUT,
                bucket.list_with_delimiter(Some(&prefix)),
            )
            .await;
            match listed {
                Ok(Ok(_)) => Ok(()),
                Ok(Err(e)) => Err(format!("cannot list the bucket: {e}")),
                Err(_) => Err(format!(
                    "the bucket did not answer in {} s (its endpoint and credentials come \
                     from AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID, … for s3://)",
                    START_CHECK_TIMEOUT.as_secs()
                )),
            }
        })
    }

    /// A bucket in this process's memory: for tests.
    pub fn in_memory(spool_dir: &Path, part_size: u64) -> Result<ObjectFiles, String> {
        let bucket = Arc::new(object_store::memory::InMemory::new());
        Self::with_bucket("memory://", bucket, Key::from("runs"), spool_dir, part_size)
    }

    fn with_bucket(
        url: &str,
        bucket: Arc<dyn Bucket>,
        prefix: Key,
        spool_dir: &Path,
        part_size: u64,
    ) -> Result<ObjectFiles, String> {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("object-store")
            .enable_all()
            .build()
            .map_err(|e| format!("cannot start the object store's runtime: {e}"))?;
        std::fs::create_dir_all(spool_dir)
            .map_err(|e| format!("cannot create {}: {e}", spool_dir.display()))?;
        Ok(ObjectFiles {
            url: url.to_string(),
            bucket,
            prefix,
            spool_dir: spool_dir.to_path_buf(),
            part_size: part_size.max(1),
            io: Io(Some(rt)),
            known: Mutex::new(HashSet::new()),
        })
    }

    fn key(&self, id: &str) -> Key {
        self.prefix.clone().join(format!("{id}.mcap").as_str())
    }

    fn manifest_key(&self, id: &str) -> Key {
        self.prefix
            .clone()
            .join(format!("{id}.mcap.upload").as_str())
    }

    /// The object at `key` (None: there is none).
    fn get(&self, key: Key) -> Result<Option<Bytes>, String> {
        let bucket = self.bucket.clone();
        self.io.wait(async move {
            match bucket.get(&key).await {
                Ok(r) => r
                    .bytes()
                    .await
                    .map(Some)
                    .map_err(|e| store_err("read", &key, e)),
                Err(e) if is_not_found(&e) => Ok(None),
                Err(e) => Err(store_err("read", &key, e)),
            }
        })
    }

    fn read_manifest(&self, id: &str) -> Result<Option<Manifest>, String> {
        let key = self.manifest_key(id);
        self.get(key.clone())?
            .map(|bytes| serde_json::from_slice(&bytes).map_err(|e| store_err("read", &key, e)))
            .transpose()
    }

    /// Uploads a local file as `key`: one request up to a part, else a multipart upload.
    fn put_file(&self, path: &Path, key: Key) -> Result<(), String> {
        let (bucket, part_size, path) = (self.bucket.clone(), self.part_size, path.to_path_buf());
        self.io.wait(async move {
            let len = std::fs::metadata(&path)
                .map_err(|e| format!("cannot read {}: {e}", path.display()))?
                .len();
            if len <= part_size {
                let bytes = std::fs::read(&path)
                    .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
                bucket
                    .put(&key, PutPayload::from(bytes))
                    .await
                    .map_err(|e| store_err("upload", &key, e))?;
                return Ok(());
            }
            let id = bucket
                .create_multipart(&key)
                .await
                .map_err(|e| store_err("start the upload of", &key, e))?;
            let mut parts = Vec::new();
            let mut at = 0;
            while at < len {
                let n = part_size.min(len - at);
                let data = read_at(&path, at, n)?;
                match bucket.put_part(&key, &id, parts.len(), data.into()).await {
                    Ok(p) => parts.push(p),
                    Err(e) => {
                        let _ = bucket.abort_multipart(&key, &id).await;
                        return Err(store_err("upload a part of", &key, e));
                    }
                }
                at += n;
            }
            bucket
                .complete_multipart(&key, &id, parts)
                .await
                .map_err(|e| store_err("complete the upload of", &key, e))?;
            Ok(())
        })
    }
}

fn read_at(path: &Path, at: u64, n: u64) -> Result<Vec<u8>, String> {
    use std::os::unix::fs::FileExt;
    let file =
        std::fs::File::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut buf = vec![0u8; n as usize];
    file.read_exact_at(&mut buf, at)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    Ok(buf)
}

/// Uploading one run while it is recorded: a task on the store's runtime.
struct ObjectUpload {
    /// Sends the file's final length (the recorder is done); dropped: abandon.
    end: Option<tokio::sync::oneshot::Sender<u64>>,
    done: std::sync::mpsc::Receiver<Result<(), String>>,
    spool: PathBuf,
    id: String,
}

/// How often an upload looks at the recorder's closed bytes.
const UPLOAD_POLL: Duration = Duration::from_millis(250);

/// Failed requests at the run's end are tried again this many times (the client itself
/// retries each request with backoff first).
const END_ATTEMPTS: usize = 3;

struct UploadTask {
    bucket: Arc<dyn Bucket>,
    key: Key,
    manifest_key: Key,
    spool: PathBuf,
    part_size: u64,
    closed: Arc<AtomicU64>,
    manifest: Option<Manifest>,
    parts: Vec<PartId>,
    node: String,
}

impl UploadTask {
    async fn run(mut self, mut end: tokio::sync::oneshot::Receiver<u64>) -> Result<(), String> {
        // Failures in a row: the first is logged, and the next tries come further apart.
        let mut failing = 0u32;
        loop {
            tokio::select! {
                len = &mut end => match len {
                    Ok(len) => return self.finish(len).await,
                    Err(_) => return Ok(()), // abandoned: parts and manifest stay
                },
                _ = tokio::time::sleep(UPLOAD_POLL * (1 << failing.min(5))) => {}
            }
            let closed = self.closed.load(Ordering::Acquire);
            // A failed part is tried again later; the run does not wait.
            match self.upload_parts(closed, false).await {
                Ok(()) if failing > 0 => {
                    tracing::info!(file = %self.key, "uploading again after {failing} failures");
                    failing = 0;
                }
                Ok(()) => {}
                Err(e) => {
                    if failing == 0 {
                        tracing::warn!(file = %self.key, "{e}; trying again");
                    }
                    failing += 1;
                }
            }
        }
    }

    /// Bytes the uploaded parts hold.
    fn uploaded(&self) -> u64 {
        self.manifest.as_ref().map_or(0, |m| m.bytes)
    }

    /// Uploads whole parts of the first `closed` bytes (and, with `last`, the rest).
    async fn upload_parts(&mut self, closed: u64, last: bool) -> Result<(), String> {
        while closed > self.uploaded() && (last || closed - self.uploaded() >= self.part_size) {
            if self.manifest.is_none() {
                let upload_id = self
                    .bucket
                    .create_multipart(&self.key)
                    .await
                    .map_err(|e| store_err("start the upload of", &self.key, e))?;
                self.manifest = Some(Manifest {
                    upload_id,
                    node: self.node.clone(),
                    ..Manifest::default()
                });
            }
            let at = self.uploaded();
            let n = self.part_size.min(closed - at);
            let (spool, upload_id) = (
                self.spool.clone(),
                self.manifest.as_ref().expect("set above").upload_id.clone(),
            );
            let data = tokio::task::spawn_blocking(move || read_at(&spool, at, n))
                .await
                .map_err(|e| e.to_string())??;
            let part = self
                .bucket
                .put_part(&self.key, &upload_id, self.parts.len(), data.into())
                .await
                .map_err(|e| store_err("upload a part of", &self.key, e))?;
            let m = self.manifest.as_mut().expect("set above");
            m.parts.push(part.content_id.clone());
            m.bytes += n;
            self.parts.push(part);
            let json = serde_json::to_vec(m).expect("manifest serialises");
            self.bucket
                .put(&self.manifest_key, PutPayload::from(json))
                .await
                .map_err(|e| store_err("record the upload of", &self.key, e))?;
        }
        Ok(())
    }

    async fn finish(mut self, len: u64) -> Result<(), String> {
        let mut last_error = String::new();
        for attempt in 0..END_ATTEMPTS {
            if attempt > 0 {
                tokio::time::sleep(Duration::from_secs(1 << attempt)).await;
            }
            match self.try_finish(len).await {
                Ok(()) => return Ok(()),
                Err(e) => {
                    tracing::warn!(file = %self.key, attempt = attempt + 1, "{e}");
                    last_error = e;
                }
            }
        }
        Err(last_error)
    }

    async fn try_finish(&mut self, len: u64) -> Result<(), String> {
        if self.manifest.is_none() && len <= self.part_size {
            // Small enough for one request.
            let spool = self.spool.clone();
            let bytes = tokio::task::spawn_blocking(move || read_at(&spool, 0, len))
                .await
                .map_err(|e| e.to_string())??;
            self.bucket
                .put(&self.key, PutPayload::from(bytes))
                .await
                .map_err(|e| store_err("upload", &self.key, e))?;
            return Ok(());
        }
        self.upload_parts(len, true).await?;
        let m = self.manifest.as_ref().expect("a part was uploaded");
        self.bucket
            .complete_multipart(&self.key, &m.upload_id, self.parts.clone())
            .await
            .map_err(|e| store_err("complete the upload of", &self.key, e))?;
        if let Err(e) = self.bucket.delete(&self.manifest_key).await {
            tracing::warn!(file = %self.key, "{}", store_err("remove", &self.manifest_key, e));
        }
        Ok(())
    }
}

impl Upload for ObjectUpload {
    fn finish(mut self: Box<Self>) -> Result<(), String> {
        let len = std::fs::metadata(&self.spool)
            .map_err(|e| format!("cannot read {}: {e}", self.spool.display()))?
            .len();
        if let Some(end) = self.end.take() {
            let _ = end.send(len);
        }
        let result = self
            .done
            .recv()
            .unwrap_or_else(|_| Err("the upload stopped".into()));
        match &result {
            Ok(()) => {
                if let Err(e) = remove_if_there(&self.spool) {
                    tracing::warn!(run = %self.id, "{e}");
                }
            }
            Err(e) => tracing::error!(
                run = %self.id,
                spool = %self.spool.display(),
                "the run file was not uploaded (it stays in the spool): {e}"
            ),
        }
        result
    }

    fn abandon(mut self: Box<Self>) {
        drop(self.end.take());
        let _ = self.done.recv();
        if let Err(e) = remove_if_there(&self.spool) {
            tracing::warn!(run = %self.id, "{e}");
        }
    }
}

impl RunFiles for ObjectFiles {
    fn describe(&self) -> String {
        crate::service::store::redact_url(&self.url)
    }

    fn spool(&self, id: &str) -> PathBuf {
        self.spool_dir.join(format!("{id}.mcap"))
    }

    fn begin(&self, id: &str, closed: Arc<AtomicU64>) -> Result<Box<dyn Upload>, String> {
        let (end_tx, end_rx) = tokio::sync::oneshot::channel();
        let (done_tx, done_rx) = std::sync::mpsc::sync_channel(1);
        let task = UploadTask {
            bucket: self.bucket.clone(),
            key: self.key(id),
            manifest_key: self.manifest_key(id),
            spool: self.spool(id),
            part_size: self.part_size,
            closed,
            manifest: None,
            parts: Vec::new(),
            node: crate::service::node_name(),
        };
        self.io.handle().spawn(async move {
            let _ = done_tx.send(task.run(end_rx).await);
        });
        Ok(Box::new(ObjectUpload {
            end: Some(end_tx),
            done: done_rx,
            spool: self.spool(id),
            id: id.to_string(),
        }))
    }

    fn meta(&self, id: &str) -> Result<Option<FileMeta>, String> {
        let (bucket, key) = (self.bucket.clone(), self.key(id));
        let meta = self.io.wait(async move {
            match bucket.head(&key).await {
                Ok(m) => Ok(Some(m)),
                Err(e) if is_not_found(&e) => Ok(None),
                Err(e) => Err(store_err("look up", &key, e)),
            }
        })?;
        Ok(meta.map(|m| {
            let tag: String = m
                .e_tag
                .unwrap_or_default()
                .chars()
                .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
                .collect();
            self.known
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .insert(id.to_string());
            FileMeta {
                len: m.size,
                version: format!("{:x}-{tag}", m.size),
            }
        }))
    }

    fn exists(&self, id: &str) -> bool {
        let known = |s: &Self| {
            s.known
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .contains(id)
        };
        known(self) || matches!(self.meta(id), Ok(Some(_)))
    }

    fn open_range(
        &self,
        id: &str,
        range: Range<u64>,
    ) -> BoxFuture<'static, Result<ByteStream, String>> {
        let (bucket, key) = (self.bucket.clone(), self.key(id));
        let handle = self.io.handle().clone();
        Box::pin(async move {
            // The body is read on the store's runtime and passed on through a channel.
            let (tx, rx) = tokio::sync::mpsc::channel::<std::io::Result<Bytes>>(4);
            let (first_tx, first_rx) = tokio::sync::oneshot::channel();
            handle.spawn(async move {
                let options = GetOptions {
                    range: (!range.is_empty()).then_some(GetRange::Bounded(range)),
                    ..GetOptions::default()
                };
                let mut stream = match bucket.get_opts(&key, options).await {
                    Ok(r) => {
                        let _ = first_tx.send(Ok(()));
                        r.into_stream()
                    }
                    Err(e) => {
                        let _ = first_tx.send(Err(store_err("read", &key, e)));
                        return;
                    }
                };
                while let Some(chunk) = stream.next().await {
                    let chunk = chunk.map_err(std::io::Error::other);
                    let failed = chunk.is_err();
                    if tx.send(chunk).await.is_err() || failed {
                        return;
                    }
                }
            });
            first_rx
                .await
                .map_err(|_| "the download stopped".to_string())??;
            let body = futures_util::stream::unfold(rx, |mut rx| async move {
                rx.recv().await.map(|c| (c, rx))
            });
            Ok(body.boxed())
        })
    }

    fn read(&self, id: &str) -> Result<Option<Vec<u8>>, String> {
        Ok(self.get(self.key(id))?.map(|b| b.to_vec()))
    }

    fn delete(&self, id: &str) -> Result<(), String> {
        self.known
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .remove(id);
        let manifest = self.read_manifest(id)?;
        let (bucket, key, manifest_key) =
            (self.bucket.clone(), self.key(id), self.manifest_key(id));
        self.io.wait(async move {
            if let Some(m) = manifest {
                // An upload that was never completed holds parts the bucket bills for.
                let _ = bucket.abort_multipart(&key, &m.upload_id).await;
            }
            for k in [&key, &manifest_key] {
                match bucket.delete(k).await {
                    Err(e) if !is_not_found(&e) => return Err(store_err("remove", k, e)),
                    _ => {}
                }
            }
            Ok(())
        })?;
        remove_if_there(&self.spool(id))
    }

    fn sizes(&self) -> Result<BTreeMap<String, u64>, String> {
        let (bucket, prefix) = (self.bucket.clone(), self.prefix.clone());
        self.io.wait(async move {
            let mut out = BTreeMap::new();
            let mut list = bucket.list(Some(&prefix));
            while let Some(m) = list.next().await {
                let m = m.map_err(|e| store_err("list", &prefix, e))?;
                if let Some(id) = m.location.filename().and_then(|f| f.strip_suffix(".mcap")) {
                    out.insert(id.to_string(), m.size);
                }
            }
            Ok(out)
        })
    }

    fn repair(
        &self,
        id: &str,
        run: &BTreeMap<String, String>,
    ) -> Result<Option<crate::sink::repair::Repaired>, String> {
        let spool = self.spool(id);
        let manifest = self.read_manifest(id)?;
        let (bucket, key) = (self.bucket.clone(), self.key(id));
        if !spool.exists() {
            // The writer ran elsewhere: complete what it uploaded, then repair a copy.
            let Some(m) = manifest.clone() else {
                return Ok(None);
            };
            let parts: Vec<PartId> = m
                .parts
                .iter()
                .map(|p| PartId {
                    content_id: p.clone(),
                })
                .collect();
            self.io.wait({
                let (bucket, key) = (bucket.clone(), key.clone());
                async move {
                    if parts.is_empty() {
                        let _ = bucket.abort_multipart(&key, &m.upload_id).await;
                    } else if let Err(e) =
                        bucket.complete_multipart(&key, &m.upload_id, parts).await
                    {
                        // Its writer may have completed it after all: the object is read
                        // below either way.
                        tracing::warn!(file = %key, "object store: cannot complete the upload: {e}");
                    }
                }
            });
            let Some(bytes) = self.read(id)? else {
                self.remove_manifest(id);
                return Ok(None);
            };
            std::fs::write(&spool, &bytes)
                .map_err(|e| format!("cannot write {}: {e}", spool.display()))?;
        } else if let Some(m) = manifest {
            // This node wrote it and its spool has every byte: the parts are not needed.
            let (bucket, key) = (bucket.clone(), key.clone());
            self.io.wait(async move {
                let _ = bucket.abort_multipart(&key, &m.upload_id).await;
            });
        }
        let repaired = crate::sink::repair::repair(&spool, run);
        let result = match repaired {
            Ok(r) => self.put_file(&spool, key).map(|_| r),
            Err(e) => Err(e),
        };
        if result.is_ok() {
            self.remove_manifest(id);
            let _ = remove_if_there(&spool);
        }
        result
    }
}

impl ObjectFiles {
    fn remove_manifest(&self, id: &str) {
        let (bucket, key) = (self.bucket.clone(), self.manifest_key(id));
        let removed = self.io.wait(async move { bucket.delete(&key).await });
        if let Err(e) = removed
            && !is_not_found(&e)
        {
            tracing::warn!(run = %id, "object store: cannot remove the upload record: {e}");
        }
    }
}

/// The bucket the tests also run against: SPHONIC_TEST_STORE (CI starts one with
/// scripts/s3-up, which also sets the AWS_* variables that reach it); `None` where it is not
/// set, which SPHONIC_REQUIRE_STORE=1 makes a failure instead of a skip.
pub fn test_store() -> Option<String> {
    super::test_server_url("SPHONIC_TEST_STORE", "SPHONIC_REQUIRE_STORE")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes an MCAP file as the recorder does: chunks closed by `flush`, the closed
    /// bytes published after each; `stop_after` chunks: the writer dies there (the file
    /// ends in an open chunk, as a killed worker's does).
    fn record(path: &Path, closed: &AtomicU64, chunks: usize, stop_after: Option<usize>) {
        let file = std::fs::File::create(path).unwrap();
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(std::io::BufWriter::new(file))
            .unwrap();
        let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
        let channel = w
            .add_channel(schema, "/probes/p", "json", &Default::default())
            .unwrap();
        for c in 0..chunks {
            for i in 0..200u64 {
                let t = (c as u64 * 200 + i) * 1000;
                let header = mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: t as u32,
                    log_time: t,
                    publish_time: t,
                };
                let text = format!(r#"{{"t":{t},"pressure":1.5,"velocity":[0]}}"#);
                w.write_to_known_channel(&header, text.as_bytes()).unwrap();
            }
            if stop_after == Some(c) {
                // Dies with the next chunk open: its bytes reach the file, never closed.
                std::mem::forget(w);
                return;
            }
            w.flush().unwrap();
            closed.store(std::fs::metadata(path).unwrap().len(), Ordering::Release);
            std::thread::sleep(UPLOAD_POLL * 2);
        }
        w.finish().unwrap();
        drop(w);
        closed.store(std::fs::metadata(path).unwrap().len(), Ordering::Release);
    }

    fn messages(bytes: &[u8]) -> usize {
        mcap::MessageStream::new(bytes).unwrap().count()
    }

    /// Reference: the spool file the recorder wrote. Measure: parts in the bucket while the
    /// run goes, the object's bytes after `finish`, what is left beside it. Tolerance:
    /// byte-exact, nothing left.
    #[test]
    fn a_run_file_goes_up_in_parts_while_it_is_recorded() {
        let dir = tempfile::tempdir().unwrap();
        let files = ObjectFiles::in_memory(dir.path(), 4096).unwrap();
        let closed = Arc::new(AtomicU64::new(0));
        let upload = files.begin("r1", closed.clone()).unwrap();
        record(&files.spool("r1"), &closed, 6, None);
        let before = files.read_manifest("r1").unwrap().expect("parts went up");
        let spooled = std::fs::read(files.spool("r1")).unwrap();
        println!(
            "{} parts ({} B) up of {} B before the end",
            before.parts.len(),
            before.bytes,
            spooled.len()
        );
        assert!(before.parts.len() >= 2, "{before:?}");
        upload.finish().unwrap();
        let stored = files.read("r1").unwrap().unwrap();
        assert_eq!(stored, spooled, "the object is the spool file");
        assert!(files.read_manifest("r1").unwrap().is_none());
        assert!(!files.spool("r1").exists(), "the spool file stays");
        let meta = files.meta("r1").unwrap().unwrap();
        assert_eq!(meta.len, spooled.len() as u64);
        assert!(files.exists("r1") && !files.exists("r2"));
        assert_eq!(files.sizes().unwrap().get("r1"), Some(&meta.len));
        files.delete("r1").unwrap();
        assert!(files.read("r1").unwrap().is_none() && files.sizes().unwrap().is_empty());
    }

    /// Reference: the messages of the chunks a dead writer had closed. Measure: what
    /// another node's repair makes of the parts in the bucket (no spool there). Tolerance:
    /// a complete file (summary, footer) holding at least the messages of the uploaded
    /// chunks and no more than were written.
    #[test]
    fn a_dead_writers_parts_are_completed_and_repaired_elsewhere() {
        let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let bucket = Arc::new(object_store::memory::InMemory::new());
        let open = |dir: &Path| {
            ObjectFiles::with_bucket("memory://", bucket.clone(), Key::from("runs"), dir, 4096)
                .unwrap()
        };
        let (writer, other) = (open(a.path()), open(b.path()));
        let closed = Arc::new(AtomicU64::new(0));
        let upload = writer.begin("r1", closed.clone()).unwrap();
        record(&writer.spool("r1"), &closed, 8, Some(5));
        std::thread::sleep(UPLOAD_POLL * 3);
        let manifest = writer.read_manifest("r1").unwrap().expect("parts went up");
        // The worker is gone (kill -9): its upload never completes.
        upload.abandon();
        assert!(
            other.read("r1").unwrap().is_none(),
            "no object before the repair"
        );
        let run: BTreeMap<String, String> =
            [("outcome".to_string(), "interrupted".to_string())].into();
        let repaired = other.repair("r1", &run).unwrap().expect("repaired");
        let bytes = other.read("r1").unwrap().unwrap();
        assert!(crate::sink::repair::is_complete(&bytes));
        let kept = messages(&bytes);
        println!(
            "{} parts ({} B) in the bucket; repaired: {} messages in {} chunks, {} B",
            manifest.parts.len(),
            manifest.bytes,
            kept,
            repaired.chunks,
            bytes.len()
        );
        // Each closed chunk holds 200 messages; the parts hold whole chunks up to the last
        // part's end.
        assert!((200..=6 * 200).contains(&kept), "{kept} messages");
        assert!(other.read_manifest("r1").unwrap().is_none());
        // A second repair has nothing to do.
        assert!(other.repair("r1", &run).unwrap().is_none());
    }

    /// Reference: the spool file on the node that wrote it. Measure: the repaired object
    /// after a restart of that node (the spool outlives the process). Tolerance: every
    /// message of the closed chunks, the upload's parts discarded.
    #[test]
    fn a_restarted_node_repairs_from_its_spool() {
        let dir = tempfile::tempdir().unwrap();
        let files = ObjectFiles::in_memory(dir.path(), 1 << 20).unwrap();
        let closed = Arc::new(AtomicU64::new(0));
        let upload = files.begin("r1", closed.clone()).unwrap();
        record(&files.spool("r1"), &closed, 4, Some(2));
        // Parts of 1 MiB: nothing went up; the process dies (its spool stays).
        drop(upload);
        assert!(files.read("r1").unwrap().is_none());
        let run = BTreeMap::new();
        files.repair("r1", &run).unwrap().expect("repaired");
        let bytes = files.read("r1").unwrap().unwrap();
        assert!(crate::sink::repair::is_complete(&bytes));
        assert_eq!(messages(&bytes), 2 * 200, "the two closed chunks");
        assert!(!files.spool("r1").exists());
    }
}
