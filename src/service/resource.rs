//! The run resource: a run's row, with the live state of a running one, as the JSON of the
//! `Run` schema (api/openapi.yaml), for GET /v1/runs/{id}, the listing and the WebSocket.

use super::Shared;
use super::error::ApiError;
use super::store::{RunRow, RunState};
use serde_json::{Value, json};
use std::sync::atomic::Ordering;

fn parse_json(text: Option<&str>) -> Value {
    text.and_then(|t| serde_json::from_str(t).ok())
        .unwrap_or(Value::Null)
}

/// The live state to show beside a row read in `state`: none while the row says queued.
/// A worker may claim the run between the row's read and this look (the 202 of a POST is
/// built that way), and the answer must not say `queued` with a backend, progress or
/// diagnostics already set; the next read shows it running.
fn live_for<T>(state: RunState, active: Option<T>) -> Option<T> {
    active.filter(|_| state != RunState::Queued)
}

/// The run resource (see the `Run` schema in api/openapi.yaml).
pub fn resource(shared: &Shared, row: &RunRow) -> Result<Value, ApiError> {
    let active = live_for(row.state, shared.active(&row.id));
    let progress = match active
        .as_ref()
        .and_then(|a| a.progress.lock().unwrap_or_else(|p| p.into_inner()).clone())
    {
        Some(p) => serde_json::to_value(p).expect("progress serialises"),
        None => parse_json(row.progress.as_deref()),
    };
    let (backend, adapter) = match active
        .as_ref()
        .and_then(|a| a.backend.lock().unwrap_or_else(|p| p.into_inner()).clone())
    {
        Some((b, a)) => (Some(b), Some(a)),
        None => (row.backend_used.clone(), row.adapter.clone()),
    };
    let diagnostics = active
        .as_ref()
        .and_then(|a| {
            a.diagnostics
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone()
        })
        .map_or(Value::Null, |d| {
            serde_json::to_value(d).expect("diagnostics serialise")
        });
    // Here, or recorded for a worker in another process.
    let cancel_requested = row.cancel_requested
        || active
            .as_ref()
            .is_some_and(|a| a.cancel.load(Ordering::Relaxed));
    let base = format!("/v1/runs/{}", row.id);
    let mut links = json!({
        "self": base,
        "probes": format!("{base}/probes"),
    });
    if row.state.is_final() && shared.files.exists(&row.id) {
        links["result"] = json!(format!("{base}/result.mcap"));
    }
    if !row.state.is_final() {
        links["cancel"] = json!(format!("{base}/cancel"));
    }
    if let Some(r) = &row.retried_as {
        links["retry"] = json!(format!("/v1/runs/{r}"));
    }
    if let Some(r) = &row.retry_of {
        links["retry_of"] = json!(format!("/v1/runs/{r}"));
    }
    Ok(json!({
        "id": row.id,
        "scene": row.scene_name,
        "method": row.method,
        "backend": row.backend,
        "backend_used": backend,
        "adapter": adapter,
        "queue": row.queue.as_str(),
        "state": row.state.as_str(),
        "queue_position": shared.store.queue_position(row)?,
        "cancel_requested": cancel_requested,
        "progress": progress,
        "diagnostics": diagnostics,
        "estimate": parse_json(Some(&row.estimate)),
        "created_at": row.created_at,
        "started_at": row.started_at,
        "finished_at": row.finished_at,
        "error": row.error,
        "divergence": parse_json(row.divergence.as_deref()),
        "summary": parse_json(row.summary.as_deref()),
        "attempt": row.attempt,
        "max_attempts": row.max_attempts,
        "links": links,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_queued_row_shows_no_live_state() {
        // Reference: the Run schema: `backend_used` is the backend that ran it, so a run
        // shown queued has none. Measure: what `live_for` keeps of a live entry, per state.
        for state in RunState::ALL {
            let kept = live_for(state, Some("sph-gpu"));
            println!("{}: {kept:?}", state.as_str());
            assert_eq!(
                kept.is_none(),
                state == RunState::Queued,
                "{}",
                state.as_str()
            );
        }
    }
}
