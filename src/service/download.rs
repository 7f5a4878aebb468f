//! `GET /v1/runs/{id}/result.mcap`: the run file, with single byte ranges (206), a strong
//! ETag, `If-None-Match` (304) and `If-Range`, so Foxglove can open the URL directly and a
//! broken download can resume; `GET /v1/runs/{id}/wav/{probe}`: one probe as a WAV file.

use super::Shared;
use super::error::ApiError;
use super::files::{FileMeta, RunFiles};
use super::query::{find_run, query_pairs};
use axum::body::Body;
use axum::extract::{Path, RawQuery, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use std::ops::Range;
use std::sync::Arc;
use std::time::Duration;

/// What a `Range` header asks of a file of `len` bytes.
#[derive(Debug, PartialEq, Eq)]
pub enum RangeRequest {
    /// No usable range: the whole file (RFC 9110 lets a server ignore what it cannot serve).
    Full,
    Partial(Range<u64>),
    /// Syntactically fine but outside the file: 416.
    Unsatisfiable,
}

/// Parses `bytes=a-b`, `bytes=a-` and `bytes=-n`; several ranges are served as the whole.
pub fn parse_range(value: &str, len: u64) -> RangeRequest {
    let Some(spec) = value.trim().strip_prefix("bytes=") else {
        return RangeRequest::Full;
    };
    if spec.contains(',') {
        return RangeRequest::Full;
    }
    let Some((a, b)) = spec.trim().split_once('-') else {
        return RangeRequest::Full;
    };
    let (a, b) = (a.trim(), b.trim());
    let parsed = match (a.is_empty(), b.is_empty()) {
        (true, true) => return RangeRequest::Full,
        (true, false) => match b.parse::<u64>() {
            Ok(0) => return RangeRequest::Unsatisfiable,
            Ok(n) => Some(len.saturating_sub(n)..len),
            Err(_) => None,
        },
        (false, _) => match (a.parse::<u64>(), b.parse::<u64>()) {
            (Ok(s), _) if s >= len => return RangeRequest::Unsatisfiable,
            (Ok(s), Ok(e)) if e >= s => Some(s..(e + 1).min(len)),
            (Ok(s), Err(_)) if b.is_empty() => Some(s..len),
            _ => None,
        },
    };
    match parsed {
        Some(r) if !r.is_empty() => RangeRequest::Partial(r),
        Some(_) => RangeRequest::Unsatisfiable,
        None => RangeRequest::Full,
    }
}

/// An ended run and its file: 409 `run-not-finished` while it is queued or running (`what`
/// says when what is asked for is complete), 404 when it ended before recording anything.
fn ended_run_file(
    shared: &Shared,
    id: &str,
    what: impl Fn(&super::store::RunRow) -> String,
) -> Result<(super::store::RunRow, FileMeta), ApiError> {
    let row = find_run(shared, id)?;
    if !row.state.is_final() {
        return Err(ApiError::conflict(
            "run-not-finished",
            format!("run {} is {}; {}", row.id, row.state.as_str(), what(&row)),
        ));
    }
    match shared.files.meta(&row.id).map_err(ApiError::internal)? {
        Some(meta) => Ok((row, meta)),
        None => Err(ApiError::not_found(format!(
            "run {} ended {} before recording anything",
            row.id,
            row.state.as_str()
        ))),
    }
}

/// Headers of a holder's answer that are passed on (CORS is this node's own).
const FROM_HOLDER: [&str; 8] = [
    "content-type",
    "content-length",
    "content-range",
    "accept-ranges",
    "etag",
    "cache-control",
    "content-disposition",
    "x-sphonic-complete",
];

/// The file of a run another process records, from that process's API (the `--advertise`
/// URL it keeps with the run's lease): the request's Range and validators go along, and
/// its answer (200/206 with the closed chunks, 304, 409, 416) comes back as it streams.
/// A holder that does not answer in 3 s gives 409: the file is here once the run ends.
async fn from_holder(
    shared: &Shared,
    url: &str,
    id: &str,
    headers: &HeaderMap,
) -> Result<Response, ApiError> {
    let mut request = shared.peers.get(format!(
        "{}/v1/runs/{id}/result.mcap",
        url.trim_end_matches('/')
    ));
    for name in [header::RANGE, header::IF_NONE_MATCH, header::IF_RANGE] {
        if let Some(v) = headers.get(&name) {
            request = request.header(name, v);
        }
    }
    if let Some(token) = shared.config.tokens.first() {
        request = request.bearer_auth(&token.secret);
    }
    let upstream = match tokio::time::timeout(Duration::from_secs(3), request.send()).await {
        Ok(Ok(r)) => r,
        failed => {
            let why = match failed {
                Ok(Err(e)) => e.to_string(),
                _ => "no answer in 3 s".to_string(),
            };
            tracing::debug!(run = %id, url, "cannot read the file from the run's holder: {why}");
            return Err(ApiError::conflict(
                "run-not-finished",
                format!(
                    "run {id} is running on the node at {url}, which cannot be reached from \
                     here: its file is here once the run ends"
                ),
            ));
        }
    };
    let status = upstream.status();
    let passed: Vec<_> = FROM_HOLDER
        .iter()
        .filter_map(|&name| Some((name, upstream.headers().get(name)?.clone())))
        .collect();
    let mut response = Response::new(Body::from_stream(upstream.bytes_stream()));
    *response.status_mut() = status;
    for (name, v) in passed {
        response
            .headers_mut()
            .insert(header::HeaderName::from_static(name), v);
    }
    Ok(response)
}

pub async fn result_mcap(
    State(shared): State<Arc<Shared>>,
    Path(id): Path<String>,
    RawQuery(raw): RawQuery,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    query_pairs(raw.as_deref(), &[])?;
    let row = find_run(&shared, &id)?;
    // A run this process is recording: its closed chunks so far.
    let partial = match shared.active(&row.id) {
        Some(active) if !row.state.is_final() => {
            let closed = active.closed.load(std::sync::atomic::Ordering::Acquire);
            if closed == 0 {
                return Err(ApiError::conflict(
                    "run-not-finished",
                    format!(
                        "run {} has no closed chunk yet (one closes every second): ask again",
                        row.id
                    ),
                ));
            }
            Some(closed)
        }
        _ => None,
    };
    // Another process records it (`sphonic worker` on a shared store): that node's answer.
    if partial.is_none() && row.state == super::store::RunState::Running {
        let holder = shared
            .store
            .holder_url(&row.id)
            .map_err(ApiError::internal)?;
        if let Some(url) = holder.filter(|u| Some(u) != shared.config.advertise.as_ref()) {
            return from_holder(&shared, &url, &row.id, &headers).await;
        }
    }
    let (row, meta) = match partial {
        Some(closed) => (
            row,
            FileMeta {
                len: closed,
                version: format!("partial-{closed:x}"),
            },
        ),
        None => ended_run_file(&shared, &id, |row| {
            format!(
                "{} (stream /v1/runs/{}/probes meanwhile; the node recording it serves its \
                 closed chunks)",
                if row.state == super::store::RunState::Queued {
                    "its file begins when it runs"
                } else {
                    "no node that records it can be found: its file is here once the run ends"
                },
                row.id
            )
        })?,
    };
    let len = meta.len;
    // A growing file's validator is weak: If-Range never matches it, so a resumed download
    // of a running run starts over rather than splicing two versions.
    let etag = match partial {
        Some(_) => format!("W/\"{}-{}\"", row.id, meta.version),
        None => format!("\"{}-{}\"", row.id, meta.version),
    };
    let header_str = |name: header::HeaderName| headers.get(name).and_then(|v| v.to_str().ok());
    if header_str(header::IF_NONE_MATCH)
        .is_some_and(|v| v == "*" || v.split(',').any(|t| t.trim() == etag))
    {
        let mut r = StatusCode::NOT_MODIFIED.into_response();
        r.headers_mut()
            .insert(header::ETAG, HeaderValue::from_str(&etag).expect("ascii"));
        return Ok(r);
    }
    let range_applies =
        header_str(header::IF_RANGE).is_none_or(|v| partial.is_none() && v.trim() == etag);
    let range = match header_str(header::RANGE) {
        Some(v) if range_applies => parse_range(v, len),
        _ => RangeRequest::Full,
    };
    let (status, span) = match range {
        RangeRequest::Full => (StatusCode::OK, 0..len),
        RangeRequest::Partial(r) => (StatusCode::PARTIAL_CONTENT, r),
        RangeRequest::Unsatisfiable => {
            return Err(ApiError::new(
                StatusCode::RANGE_NOT_SATISFIABLE,
                "range-not-satisfiable",
                "Range not satisfiable",
                format!("the run file has {len} bytes; the requested range lies outside it"),
            )
            .with_header(header::CONTENT_RANGE, format!("bytes */{len}")));
        }
    };
    let stream = match partial {
        // The spool: where this process records, whether or not the files go to a bucket.
        Some(_) => super::files::LocalFiles {
            dir: shared.runs_dir.clone(),
        }
        .open_range(&row.id, span.clone())
        .await
        .map_err(|e| {
            ApiError::conflict(
                "run-not-finished",
                format!(
                    "run {} ended while its file was asked for ({e}): ask again",
                    row.id
                ),
            )
        })?,
        None => shared
            .files
            .open_range(&row.id, span.clone())
            .await
            .map_err(ApiError::internal)?,
    };
    let body = Body::from_stream(stream);
    let mut response = (status, body).into_response();
    let h = response.headers_mut();
    let set = |h: &mut HeaderMap, name: header::HeaderName, v: String| {
        h.insert(name, HeaderValue::from_str(&v).expect("ascii header"));
    };
    set(h, header::CONTENT_TYPE, "application/octet-stream".into());
    set(
        h,
        header::CONTENT_LENGTH,
        (span.end - span.start).to_string(),
    );
    set(h, header::ACCEPT_RANGES, "bytes".into());
    set(h, header::ETAG, etag);
    let name = crate::analysis::file_name_part(&row.scene_name);
    set(
        h,
        header::CONTENT_DISPOSITION,
        format!("attachment; filename=\"{name}-{}.mcap\"", &row.id[..8]),
    );
    if partial.is_some() {
        // Its closed chunks: sphonic's reader and MCAP stream readers that tolerate a
        // missing footer take them; the whole file, with summary, comes once the run ends.
        set(h, header::CACHE_CONTROL, "no-store".into());
        set(
            h,
            header::HeaderName::from_static("x-sphonic-complete"),
            "false".into(),
        );
    }
    if status == StatusCode::PARTIAL_CONTENT {
        set(
            h,
            header::CONTENT_RANGE,
            format!("bytes {}-{}/{len}", span.start, span.end - 1),
        );
    }
    Ok(response)
}

/// `GET /v1/runs/{id}/wav/{probe}`: one probe of a finished run as a mono 32-bit float WAV
/// at the probe's sample rate, the pressures in Pa (`normalize=true`: scaled to a peak of
/// 0.99 for listening, the scale in `X-Sphonic-Scale`). The same file as `sphonic report
/// --wav`.
pub async fn probe_wav(
    State(shared): State<Arc<Shared>>,
    Path((id, probe)): Path<(String, String)>,
    RawQuery(raw): RawQuery,
) -> Result<Response, ApiError> {
    let pairs = query_pairs(raw.as_deref(), &["normalize"])?;
    let normalize = match super::query::param(&pairs, "normalize") {
        None | Some("false") => false,
        Some("true") => true,
        Some(other) => {
            return Err(ApiError::bad_request(
                "bad-query",
                format!("query parameter `normalize`: `{other}` is not true or false"),
            ));
        }
    };
    let (row, _) = ended_run_file(&shared, &id, |_| {
        "its probes are complete when the run ends".into()
    })?;
    let (reader, run) = (shared.clone(), row.id.clone());
    let file = tokio::task::spawn_blocking(move || {
        let bytes = reader
            .files
            .read(&run)?
            .ok_or_else(|| format!("run {run}'s file is gone"))?;
        crate::analysis::report::RunFile::from_bytes(&bytes)
    })
    .await
    .map_err(ApiError::internal)?
    .map_err(ApiError::internal)?;
    let Some(series) = file.probes.get(&probe) else {
        let names: Vec<&str> = file.probes.keys().map(String::as_str).collect();
        return Err(ApiError::not_found(format!(
            "run {} has no probe `{probe}` (it has {})",
            row.id,
            if names.is_empty() {
                "none".to_string()
            } else {
                names.join(", ")
            }
        )));
    };
    let (bytes, _, scale) =
        crate::analysis::wav::probe_wav(&probe, series, normalize).map_err(|e| {
            ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "no-wav",
                "The probe cannot be written as WAV",
                e,
            )
        })?;
    let name = crate::analysis::file_name_part(&probe);
    let disposition = format!("attachment; filename=\"{name}-{}.wav\"", &row.id[..8]);
    let mut response = (StatusCode::OK, bytes).into_response();
    let h = response.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static("audio/wav"));
    h.insert(
        header::CONTENT_DISPOSITION,
        HeaderValue::from_str(&disposition).expect("ascii header"),
    );
    h.insert(
        header::HeaderName::from_static("x-sphonic-scale"),
        HeaderValue::from_str(&format!("{scale:e}")).expect("ascii header"),
    );
    Ok(response)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges() {
        use RangeRequest::*;
        assert_eq!(parse_range("bytes=0-9", 100), Partial(0..10));
        assert_eq!(parse_range("bytes=90-", 100), Partial(90..100));
        assert_eq!(parse_range("bytes=-10", 100), Partial(90..100));
        assert_eq!(parse_range("bytes=-500", 100), Partial(0..100));
        assert_eq!(parse_range("bytes=50-500", 100), Partial(50..100));
        assert_eq!(parse_range("bytes=100-", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=-0", 100), Unsatisfiable);
        assert_eq!(parse_range("bytes=5-2", 100), Full);
        assert_eq!(parse_range("bytes=0-1,5-6", 100), Full);
        assert_eq!(parse_range("items=0-1", 100), Full);
        assert_eq!(parse_range("bytes=x-y", 100), Full);
    }
}
